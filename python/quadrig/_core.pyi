"""Types of ``quadrig._core``, the Rust core's Python module (pyo3).

Every public function, class and property, typed and documented. Arrays are
numpy float64 unless said otherwise; lengths are in the capture's units.
Bad arguments raise TypeError (wrong type) or ValueError (wrong value), with
a message that starts with the argument's name.
"""

import os
import pathlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Final, Literal, TypeAlias, final

import numpy as np
import numpy.typing as npt

__version__: Final[str]

COEFFICIENT_NAMES: Final[list[str]]
MIN_MARKERS: Final[int]
"""Markers a segment needs to be fitted (a rigid fit needs 3)."""
MARKER_SET_NAMES: Final[list[str]]
"""The standard marker sets the auto segmentation recognises."""
SEGMENT_MAP_SUFFIX: Final[str]
"""Suffix of the map kept beside a take (``walk.c3d`` -> ``walk.segments.json``)."""
SEGMENT_FOLDER_MAP: Final[str]
"""File name of the map shared by a folder's takes."""
"""The 18 deformation coefficients, in the column order of ``coefficients``."""

Model: TypeAlias = Literal["rigid", "weighted", "quadratic"]
LocalFrame: TypeAlias = Literal["principal", "first", "optimal"]
JointKind: TypeAlias = Literal["universal", "hinge"]
Units: TypeAlias = Literal["mm", "cm", "m"]
BodyMethod: TypeAlias = Literal["auto", "segments", "body"]
"""How ``fit_body`` fits a take: "auto" (the default) is "body" where the
labels follow a full-body marker set and no segments are given, else
"segments" (``body_method``)."""
ReweightKind: TypeAlias = Literal["covariance", "scalar", "huber"]
"""Per-marker weights of the ``method="body"`` fit (``fit_body(reweight=)``;
"covariance" by default, ``fit_defaults()["reweight"]``), refitted from the
residuals of the unweighted fit: "covariance" a 3×3
inverse covariance per marker in its bone's frame (markers that slide along
a direction count less along it), "scalar" one inverse variance per marker,
"huber" Huber weights per sample on the residual norm (outliers count less)."""
UpAxis: TypeAlias = Literal["Z", "Y"]
ChainKind: TypeAlias = Literal["leg", "arm", "legs"]
PointKind: TypeAlias = Literal[
    "marker", "modeled", "angle", "force", "moment", "power", "scalar", "reaction"
]
Stage: TypeAlias = Literal["idle", "segments", "tree", "joints", "done", "cancelled", "failed"]
StrPath: TypeAlias = str | os.PathLike[str]
SegmentGroups: TypeAlias = list[tuple[str, list[str]]]
"""(segment name, marker labels) in map order."""
ParentPairs: TypeAlias = list[tuple[str, str]]
"""(parent, child) segment names: the order of Body.tree and fit_body."""
MapParts: TypeAlias = tuple[SegmentGroups, ParentPairs, str]
"""(segments, parents, source) of a segment map."""
FloatArray: TypeAlias = npt.NDArray[np.float64]
IntArray: TypeAlias = npt.NDArray[np.integer[Any]]
Positions: TypeAlias = FloatArray | np.ma.MaskedArray[Any, np.dtype[np.float64]]
"""(frames, markers, 3) float64, NaN where missing; masked samples of a
``numpy.ma`` array are missing too."""

class Cancelled(Exception):
    """Raised by ``fit_body`` when its ``FitProgress`` was cancelled. Not a
    ValueError: handlers of bad input do not swallow it."""

def check_positions(positions: Positions) -> tuple[FloatArray, list[float]]:
    """Validate a positions array: a copy of it (masked samples NaN) and the
    fraction of frames each marker is missing in."""

# -- segment fits ---------------------------------------------------------------

@final
class SegmentFit:
    """Result of ``fit_segment``: rigid motion, rest shape, deformation
    coefficients (w = R·scale·[Γ Ω Λ]·s̃(s/scale) + t), error."""

    @property
    def rotations(self) -> FloatArray:
        """(F, 3, 3) rotation of each frame (local → capture)."""
    @property
    def translations(self) -> FloatArray:
        """(F, 3) translation of each frame."""
    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """(F,) False for unsolved frames (motion interpolated)."""
    @property
    def rest_shape(self) -> FloatArray:
        """(P, 3) rest shape in the local frame, centred."""
    @property
    def scale(self) -> float:
        """RMS radius of the rest shape."""
    @property
    def coefficients(self) -> FloatArray:
        """(F, 18) coefficients in ``coefficient_names`` order."""
    @property
    def coefficient_names(self) -> list[str]: ...
    @property
    def reconstruction(self) -> FloatArray:
        """(F, P, 3) model positions of every marker, also where it was missing."""
    @property
    def error_percent(self) -> float:
        """100·‖W − Ŵ‖/‖W‖ on the registered visible samples."""
    @property
    def iterations(self) -> int:
        """Levenberg–Marquardt iterations."""
    @property
    def converged(self) -> bool: ...
    @property
    def unsolved_frames(self) -> list[int]:
        """Frames with fewer than 3 visible non-collinear markers."""
    @property
    def model(self) -> Model: ...
    @property
    def frame(self) -> LocalFrame: ...
    @property
    def summary(self) -> dict[str, Any]:
        """Why and how the LM stopped (Ceres' Solver::Summary): termination
        ("function_tolerance", "parameter_tolerance", "gradient_tolerance",
        "cost_floor", "max_iterations", "damping_exploded"; "not_run" for
        rigid and weighted), message, initial_cost, final_cost (normalised
        units) and iterations (one dict per LM iteration: iteration, cost,
        step_norm, damping, bounds_active, accepted)."""
    @property
    def termination(self) -> str:
        """Why the LM stopped: summary["termination"]."""
    @property
    def outliers(self) -> list[tuple[int, int, float, str]]:
        """Samples the outlier screen excluded before the fit, as (marker
        index, frame, residual to the final model in capture units, reason:
        "distances", "swap" or "residual")."""
    def to_dict(self) -> dict[str, Any]:
        """Everything as plain lists and numbers (JSON-serialisable): model,
        frame, volume, bound, regularization ("auto" or ρ), the per-frame
        arrays, error_percent, iterations, converged, unsolved_frames,
        summary."""

def fit_segment(
    positions: Positions,
    model: Model = "quadratic",
    frame: LocalFrame = "principal",
    volume: bool = True,
    bound: float = 0.5,
    max_iterations: int = 100,
    tolerance: float = 1e-06,
    regularization: float | None = None,
    weighted_iterations: int | None = None,
) -> SegmentFit:
    """Fit one body segment. ``regularization``: None for the automatic
    prior toward rigid (strong below ~8 markers, off from 20), or a fixed
    relative weight ρ ≥ 0. ``weighted_iterations``: alternations of the
    weighted factorization (None: 50 for the weighted model, 5 as the
    quadratic model's start). The fit runs without the GIL."""

def synthetic_cube(
    frames: int = 500,
    deformation: float = 0.3,
    noise: float = 0.0,
    missing: float = 0.0,
    gap: int = 0,
    seed: int = 0,
) -> dict[str, Any]:
    """The paper's synthetic cube (156 points) with ground truth: positions
    (noisy, NaN where missing), clean, rotations, translations,
    coefficients, rest_shape (arrays) and scale."""

# -- bodies ---------------------------------------------------------------------

@final
class FitProgress:
    """Progress of one ``fit_body`` call, and its cancel switch. Poll it from
    another thread while the fit runs (the fit releases the GIL). One object
    per fit: a cancel is final, and passing it to a second fit while the
    first runs raises ValueError."""

    def __init__(self) -> None: ...
    def cancel(self) -> None:
        """Ask the fit to stop; it raises ``Cancelled`` soon after. Safe from
        any thread."""
    @property
    def cancelled(self) -> bool: ...
    @property
    def segments_total(self) -> int: ...
    @property
    def segments_started(self) -> int:
        """Segments whose fit began (never more after a cancel)."""
    @property
    def segments_done(self) -> int: ...
    @property
    def joints_total(self) -> int: ...
    @property
    def joints_done(self) -> int: ...
    @property
    def iterations(self) -> int:
        """Levenberg–Marquardt iterations so far, summed over segments."""
    @property
    def fraction(self) -> float:
        """Share of the work done in [0, 1], monotone during a fit."""
    @property
    def stage(self) -> Stage: ...
    @property
    def segment(self) -> str | None:
        """The segment most recently begun, or None."""

@final
class Joint:
    """A joint between a parent and a child segment (``Body.joints``)."""

    @property
    def parent(self) -> str: ...
    @property
    def child(self) -> str: ...
    @property
    def name(self) -> str:
        """ "parent-child"."""
    @property
    def kind(self) -> JointKind: ...
    @property
    def forced(self) -> bool:
        """The kind was forced by ``joint_types``."""
    @property
    def centre_parent(self) -> FloatArray:
        """(3,) centre in the parent's local frame."""
    @property
    def centre_child(self) -> FloatArray:
        """(3,) centre in the child's local frame."""
    @property
    def axis_parent(self) -> FloatArray | None:
        """(3,) unit hinge axis in the parent's frame; None if universal."""
    @property
    def axis_child(self) -> FloatArray | None:
        """(3,) unit hinge axis in the child's frame; None if universal."""
    @property
    def centre_world(self) -> FloatArray:
        """(F, 3) centre in the world per frame, NaN where unknown."""
    @property
    def residual(self) -> float:
        """RMS mismatch of the two segments' predictions of the centre."""
    @property
    def residual_mm(self) -> float | None:
        """``residual`` in mm; None when the body's units are unknown."""
    @property
    def off_axis_deg(self) -> float: ...
    @property
    def rotation_deg(self) -> float: ...
    @property
    def conditioning(self) -> float: ...
    @property
    def frames_used(self) -> int: ...
    @property
    def degenerate(self) -> bool: ...
    @property
    def warnings(self) -> list[str]: ...
    def to_dict(self) -> dict[str, Any]:
        """Plain lists and numbers: the entry of ``Body.to_dict()["joints"]``
        plus ``centre_world``."""

@final
class Body:
    """A fitted body: segments, joints, tree."""

    @property
    def segment_names(self) -> list[str]: ...
    @property
    def bind_names(self) -> list[str]:
        """The columns of ``bind``'s weights and ``deformation_at``'s
        segment_weights: ``segment_names`` (``method="segments"``) or the
        skeleton's bones (``method="body"``)."""
    def segment(self, name: str) -> dict[str, Any]:
        """One segment's fit as a dict of numpy arrays (with ``name`` and
        ``markers``); KeyError for an unknown name."""
    @property
    def segments(self) -> dict[str, SegmentFit]: ...
    @property
    def bind_segments(self) -> dict[str, SegmentFit]:
        """The segment fits ``bind`` binds to, by ``bind_names``:
        ``segments``, or for ``method="body"`` each bone's (its local marker
        frame's rigid motion, rest shape and soft-tissue coefficients; its
        ``reconstruction`` is the body model's)."""
    @property
    def joints(self) -> list[Joint]:
        """One per tree edge, parents first."""
    @property
    def root(self) -> str: ...
    @property
    def tree(self) -> list[tuple[str, str]]:
        """(parent, child) pairs, parents first."""
    @property
    def warnings(self) -> list[str]: ...
    @property
    def units(self) -> Units | None: ...
    @property
    def frames(self) -> int: ...
    @property
    def method(self) -> Literal["segments", "body"]:
        """How ``fit_body`` fitted this take ("auto" resolved)."""
    def animation(self, rate: float = 100.0) -> Animation | None:
        """The articulated skeleton's motion of a ``method="body"`` fit
        (None for ``method="segments"``)."""
    @property
    def skeleton(self) -> dict[str, Any] | None:
        """The articulated skeleton of a ``method="body"`` fit as plain data
        (source, bones, parents, joint_models, bone_lengths, markers,
        marker_rms, bone_rms, termination, message, iterations,
        centre_source, dropped, warnings, soft_bones, soft_costs,
        reweighting, joint_widths); None for ``method="segments"``.
        ``joint_widths``: the measured widths of ``fit_body(subject=)`` the
        joint-marker rules took in place of the anthropometric proportions,
        by Plug-in Gait name in mm ({} when none applies). ``reweighting``: None
        for the unweighted fit (``fit_body(reweight=None)``), else {"kind", "rounds" (weighted
        refits run), "objective" (after the unweighted fit and each kept
        round, non-increasing), "rejected" (the last refit raised it and was
        not kept), "iterations" (LM iterations of the refits), "frames" (the
        frames the rounds ran on: the take's, or on takes of 400 frames and
        more the coarse subsample's, whose weights then go to one weighted
        fit of the whole take)}."""
    def write_bvh(
        self, path: StrPath, rate: float = 100.0, up_axis: UpAxis = "Z", scale: float = 1.0
    ) -> None:
        """Write the articulated skeleton as BVH (``method="body"`` only)."""
    def to_dict(self) -> dict[str, Any]:
        """The JSON-serialisable report (what ``quadrig fit`` writes as
        report.json): segments, segment_names, joints, root, tree, edges,
        warnings, units."""
    def rig(
        self, name: str = "quadrig", rate: float = 100.0, unit_to_metres: float | None = None
    ) -> dict[str, Any]:
        """The rig as plain lists and numpy arrays (bones, meshes).
        ``unit_to_metres`` defaults to the body's units."""
    def export_gltf(
        self,
        path: StrPath,
        name: str = "quadrig",
        rate: float = 100.0,
        unit_to_metres: float | None = None,
        up_axis: UpAxis = "Z",
    ) -> None:
        """Write the rig as glTF 2.0 (``.glb``, or ``.gltf`` + ``.bin``)."""
    def bind(
        self,
        vertices: FloatArray,
        weights: FloatArray,
        rest_frame: int,
        *,
        compress: bool = True,
        energy: float = 0.99,
        attenuate: bool = True,
        progress: Callable[[float], bool | None] | None = None,
    ) -> Bound:
        """Bind a character mesh: ``vertices`` (V, 3) world coordinates at
        ``rest_frame``, ``weights`` (V, S) segment weights (columns in
        ``bind_names`` order, rows summing to 1 or all 0; a ``method="body"``
        fit binds to its bones). Compressed
        keys keep ``energy`` of each segment's displacement; ``attenuate``
        applies the far-field rule. ``progress(fraction)`` after each
        segment; returning False raises ``Cancelled``."""
    def deformation_at(
        self,
        points: FloatArray,
        segment_weights: FloatArray,
        frames: Sequence[int] | None = None,
        *,
        rest_frame: int | None = None,
        attenuate: bool = True,
    ) -> FloatArray:
        """(F, P, 3) soft-tissue displacement (world axes) of points given
        in world coordinates at ``rest_frame`` (default: the rig's rest
        frame), at each of ``frames`` (default: all)."""

@final
class Bound:
    """A character mesh bound to a fitted body (``Body.bind``): rest-space
    basis, shape keys (offsets and per-frame values) and, per segment, what
    the compression and the far-field rule did. Capture units and axes."""

    @property
    def segments(self) -> list[str]:
        """Segment of each column of the weights (``Body.bind_names``)."""
    @property
    def keys(self) -> list[str]:
        """Shape-key names: ``"<segment>:<coefficient>"`` (exact keys, Γ33
        included) or ``"<segment>:pc01"``... (compressed)."""
    @property
    def key_segment(self) -> list[int]:
        """Index into ``segments`` of each key."""
    @property
    def bone_of(self) -> dict[str, str]:
        """Segment -> name of the rig bone that carries it."""
    @property
    def rest_frame(self) -> int: ...
    @property
    def frames(self) -> int: ...
    @property
    def basis(self) -> FloatArray:
        """(V, 3) rest-space vertices: skinned with the rig's bones at
        ``rest_frame`` they give the vertices passed to ``bind``."""
    @property
    def offsets(self) -> npt.NDArray[np.float32]:
        """(K, V, 3) float32: each key's displacement at value 1, rest space
        (weights and attenuation included); a new array on every access."""
    @property
    def values(self) -> FloatArray:
        """(F, K) key values per frame."""
    @property
    def residual(self) -> dict[str, float]:
        """Segment -> relative residual energy of the compression (0 for
        exact keys)."""
    @property
    def components(self) -> dict[str, int]:
        """Segment -> number of keys kept."""
    @property
    def limit(self) -> dict[str, float]:
        """Segment -> far-field bound: its largest marker displacement over
        the take."""
    def max_displacement(self) -> FloatArray:
        """(V,) largest soft-tissue displacement of each vertex over the take."""
    def displacement(self, frame: int) -> FloatArray:
        """(V, 3) ``values[frame] @ offsets``, rest space."""
    def evaluate(self, frame: int) -> FloatArray:
        """(V, 3) world positions at ``frame``: shape keys, then
        linear-blend skinning with the rig's bones."""
    def export_gltf(
        self,
        path: StrPath,
        faces: IntArray | None = None,
        name: str = "quadrig",
        rate: float = 100.0,
        unit_to_metres: float | None = None,
        up_axis: UpAxis = "Z",
    ) -> None:
        """Write the bound character as glTF 2.0 (``.glb``, or ``.gltf`` +
        ``.bin``): the rig's skin, the mesh (``faces`` (T, 3) triangles, or
        points), one morph target per key, animated bones and key values."""

JointModel: TypeAlias = Literal["free", "spherical", "hinge", "hinge2"]
EulerOrder: TypeAlias = Literal["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]
MarkerAttach: TypeAlias = tuple[str, str, npt.ArrayLike]
"""(marker label, bone name, offset (3,) in the bone's frame)."""

@final
class Animation:
    """An articulated skeleton's motion: bones in a tree (parents first, the
    root first with a free joint), each bone's joint centre ``offsets[b]`` in
    its parent's frame, per frame a local rotation per bone and the root's
    translation. World pose: ``T_root = Trans(t) Rot(q_root)``,
    ``T_b = T_parent Trans(offset_b) Rot(q_b)``. Lengths in the capture's
    units; ``rate`` in frames per second."""

    def __new__(
        cls,
        names: Sequence[str],
        parents: Sequence[int | None],
        joints: Sequence[JointModel],
        offsets: npt.ArrayLike,
        tails: npt.ArrayLike,
        rotations: npt.ArrayLike,
        root_translation: npt.ArrayLike,
        valid: Sequence[bool] | None = None,
        axes: npt.ArrayLike | None = None,
        rate: float = 100.0,
        units: Units | None = None,
    ) -> Animation:
        """``offsets``, ``tails``: (B, 3); ``rotations``: (F, B, 4) unit
        quaternions w, x, y, z; ``root_translation``: (F, 3); ``axes``:
        (B, 2, 3), the hinge axis (two-dof hinge: flexion, second) in the
        bone's frame, needed for hinge joints."""
    @property
    def names(self) -> list[str]: ...
    @property
    def parents(self) -> list[int | None]: ...
    @property
    def joints(self) -> list[JointModel]: ...
    @property
    def axes(self) -> FloatArray: ...
    @property
    def offsets(self) -> FloatArray: ...
    @property
    def tails(self) -> FloatArray: ...
    @property
    def rotations(self) -> FloatArray: ...
    @property
    def root_translation(self) -> FloatArray: ...
    @property
    def valid(self) -> list[bool]: ...
    @property
    def frames(self) -> int: ...
    @property
    def rate(self) -> float: ...
    @property
    def units(self) -> Units | None: ...
    def joint_positions(self) -> FloatArray:
        """(F, B, 3) world joint centres (forward kinematics)."""
    def world_poses(self) -> FloatArray:
        """(F, B, 4, 4) world pose of every bone frame."""
    def write_bvh(
        self, path: StrPath, up_axis: UpAxis = "Z", scale: float = 1.0, order: EulerOrder = "ZXY"
    ) -> None:
        """Write BVH (Y up: ``up_axis`` is the capture's; lengths times
        ``scale``; rotation channels in ``order``), atomically."""
    def rig(
        self,
        name: str = "quadrig",
        markers: Sequence[MarkerAttach] | None = None,
        unit_to_metres: float | None = None,
    ) -> dict[str, Any]:
        """The connected rig as plain lists and numpy arrays (what the
        add-on writes): bones on their joints, ``connected`` where a bone's
        head is its parent's tail; one mesh per bone with markers."""
    def export_gltf(
        self,
        path: StrPath,
        name: str = "quadrig",
        markers: Sequence[MarkerAttach] | None = None,
        unit_to_metres: float | None = None,
        up_axis: UpAxis = "Z",
    ) -> None:
        """Write the connected rig as glTF 2.0 (``.glb``, or ``.gltf`` + ``.bin``)."""

def fit_body(
    positions: Positions,
    labels: Sequence[str],
    segments: Literal["prefix"] | Mapping[str, Sequence[str]] | None = "prefix",
    parents: Iterable[tuple[str, str]] | Mapping[str, str] | None = None,
    joint_types: Literal["auto"] | Mapping[str, JointKind] | None = "auto",
    model: Model = "quadratic",
    volume: bool = True,
    bound: float = 0.5,
    root: str | None = None,
    units: Units | None = None,
    regularization: float | None = None,
    progress: FitProgress | None = None,
    method: BodyMethod = "auto",
    marker_set: str = "auto",
    reweight: ReweightKind | Literal["auto"] | None = "auto",
    subject: Mapping[str, float] | None = None,
) -> Body:
    """Fit every segment, the skeleton tree and its joints.

    ``method="auto"`` (the default) fits as ``"body"`` where the labels
    follow a full-body marker set (Plug-in Gait, CMU, CGM 2) and no
    ``segments`` are given, else as ``"segments"`` (``body_method``);
    ``Body.method`` says which ran, and a named ``marker_set`` asks for
    ``"body"``.

    ``method="body"`` also fits one articulated skeleton over the take, its
    bones from a full-body marker set (``marker_set``) or from ``segments``
    given as a dict with ``parents``; with the quadratic model its bones
    with 4 markers or more get the soft tissue of the rig's shape keys
    (``bound`` and ``regularization`` as for the segments). ``reweight``:
    the skeleton's per-marker weights (``ReweightKind``; a few more LM
    runs), recorded in ``Body.skeleton["reweighting"]``: "auto" (the
    default) the core's default kind, ``fit_defaults()["reweight"]``
    ("covariance"), where the take is fitted as a body; None unweighted;
    a kind asks for it (body fits only). ``subject`` (not with
    ``method="segments"``; unused where "auto" fits segments): the subject's
    measurements as ``Capture.subject`` gives them; the knee, ankle and
    elbow widths in it (``LKneeWidth``, ... mm) replace the
    anthropometric proportions of the joint-marker rules.

    ``parents``: (parent, child) pairs — the order of ``Body.tree`` and of
    segment-map files — or a dict {child: parent}; None finds the tree from
    the motion. ``joint_types``: keys are child segments or "parent-child".
    ``progress``: poll from another thread, cancel to raise ``Cancelled``."""

def body_method(
    labels: Sequence[str],
    present: Sequence[bool] | None = None,
    method: BodyMethod = "auto",
    segments_given: bool = False,
) -> Literal["segments", "body"]:
    """The method ``fit_body`` runs on a take with ``labels`` (``present``:
    each column seen in some frame; None: all are): "auto" is "body" where
    the labels follow a full-body marker set and ``segments_given`` is
    false, else "segments"; the core's one rule."""

def seen_markers(positions: Positions) -> list[bool]:
    """Per marker column of ``positions`` (frames × markers × 3), whether
    it is seen (finite) in some frame: the ``present`` of ``body_method``,
    ``segment_labels`` and ``segment_take``; the core's rule."""

def synthetic_chain(
    kind: ChainKind = "leg",
    frames: int = 400,
    soft_tissue_mm: float = 0.0,
    noise: float = 0.0,
    seed: int = 1,
    rate: float = 100.0,
    markers_per_segment: int | None = None,
) -> dict[str, Any]:
    """A synthetic chain with known joints, in mm: positions, labels,
    segments, parents (of each segment), markers, rate, units, motions and
    the true joints."""

# -- full bodies ----------------------------------------------------------------

BODY_MARKER_SET_NAMES: Final[list[str]]
"""The full-body marker sets ``body_spec`` knows (its ``marker_set`` values
besides "auto")."""

def synthetic_humanoid(
    frames: int = 600,
    seed: int = 1,
    soft_tissue_mm: float = 15.0,
    gaps: int = 12,
    clusters: bool = False,
    noise: float = 0.0,
    rate: float = 100.0,
    gap_frames: int = 30,
    amplitude: float = 1.0,
) -> dict[str, Any]:
    """A synthetic full body with its truth, in mm: 15 bones, Plug-in Gait's
    39 markers (``clusters``: 4-marker plates on thighs and shanks), a walk
    plus a random range of motion scaled by ``amplitude``, soft tissue of
    about ``soft_tissue_mm`` growing with joint angle, ``gaps`` occlusions of
    3 to ``gap_frames`` frames.

    Keys: positions (F, M, 3), labels, bones, parents (index or None),
    joint_models, markers and columns (per bone), offsets (B, 3: each joint
    centre in its parent's frame), bone_lengths (B, NaN for the root),
    joint_positions (F, B, 3), local_rotations (F, B, 3, 3),
    root_translation (F, 3), marker_bones, marker_offsets (M, 3: true rest
    offsets in the bone's frame), soft_tissue (F, M, 3, in the bone's frame),
    gaps ((marker, start, frames)), rate, units, subject (the knee, ankle
    and elbow widths a lab would measure, ``LKneeWidth``, ... mm, for
    ``fit_body(subject=)``)."""

def body_spec(
    labels: Sequence[str],
    marker_set: str = "auto",
    present: Sequence[bool] | npt.NDArray[np.bool_] | None = None,
    segments: Mapping[str, Sequence[str]] | None = None,
    parents: ParentPairs | Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The full-body skeleton of a take's labels, by a marker set ("auto":
    the one the labels follow, or one of ``BODY_MARKER_SET_NAMES``) or by a
    segment map (``segments`` and ``parents``: joints "auto"). ``labels``:
    the take's markers (``Capture.select_kinds().labels``; model outputs
    would count against the set's coverage). ``present``: which labels are
    ever seen (``missing_fraction() < 1``; the others count as absent).

    Keys: source, bones, parents (index or None), joint_models, markers and
    columns (per bone), dropped (bones left out, having no markers),
    missing ((label, bone) of the set not in the take), unassigned (labels
    on no bone), warnings. A bone without markers that a bone below it
    needs, or labels of no set, raise ValueError naming it."""

# -- captures -------------------------------------------------------------------

@final
class Capture:
    """A motion capture take (C3D or TRC)."""

    @property
    def labels(self) -> list[str]: ...
    @property
    def positions(self) -> FloatArray:
        """(frames, markers, 3), NaN where missing, in ``units``."""
    @property
    def rate(self) -> float: ...
    @property
    def units(self) -> Units: ...
    @property
    def first_frame(self) -> int: ...
    @property
    def warnings(self) -> list[str]: ...
    @property
    def residuals(self) -> npt.NDArray[np.float32] | None:
        """(frames, markers) residuals, or None (TRC)."""
    @property
    def camera_masks(self) -> npt.NDArray[np.uint8] | None:
        """(frames, markers) camera masks (C3D), or None."""
    @property
    def events(self) -> list[dict[str, Any]]:
        """Dicts with label, context, time (s)."""
    @property
    def frames(self) -> int: ...
    @property
    def markers(self) -> int: ...
    @property
    def source(self) -> str: ...
    @property
    def subject(self) -> dict[str, float]:
        """The subject's measurements the file stores (C3D PROCESSING,
        e.g. ``LKneeWidth`` in mm), in file order; empty for TRC."""
    @property
    def kinds(self) -> list[PointKind]:
        """What each column holds ("marker", "modeled", "angle", ...)."""
    def kind_counts(self) -> dict[PointKind, int]: ...
    def select_kinds(self, kinds: Sequence[PointKind] | None = None) -> Capture:
        """Only the given kinds of columns (default: the markers)."""
    def to_meters(self) -> Capture: ...
    def missing_fraction(self) -> FloatArray:
        """(markers,) fraction of frames each marker is missing in."""
    def index_of(self, label: str) -> int | None: ...
    def __len__(self) -> int: ...

def read(path: StrPath) -> Capture:
    """Read a C3D or TRC file (by extension)."""

def read_c3d(path: StrPath) -> Capture:
    """Read a C3D file."""

def read_trc(path: StrPath) -> Capture:
    """Read an OpenSim TRC file."""

def write_atomic(path: StrPath, data: bytes) -> None:
    """Write data to path atomically (temporary file in the same folder,
    fsync, rename): on failure the earlier file is left as it was and
    OSError names the path."""

# -- segmentation (the core's one implementation: maps, marker sets, the
# prefix rule and the auto policy; quadrig.segment_map wraps the map parts)

def parse_segment_map(
    data: str | bytes, source: str = "segment map"
) -> tuple[SegmentGroups, ParentPairs]:
    """A map from JSON text or bytes: its segments and (parent, child)
    pairs; ValueError naming source."""

def load_segment_map(path: StrPath) -> tuple[SegmentGroups, ParentPairs]:
    """A map file: its segments and (parent, child) pairs; ValueError naming
    the file (unreadable ones too)."""

def check_segment_map(
    segments: SegmentGroups, parents: ParentPairs, source: str = "segment map"
) -> tuple[SegmentGroups, ParentPairs]:
    """The map's checks on parts built in Python; returns them unchanged."""

def match_labels(segments: SegmentGroups, labels: Sequence[str]) -> tuple[list[str], SegmentGroups]:
    """(missing, present) of a map's segments against a take's labels
    (Subject: prefixes matched when unique)."""

def parent_order(segments: SegmentGroups, parents: ParentPairs) -> list[str]:
    """Segment names, parents first."""

def match_marker_set(labels: Sequence[str]) -> tuple[str, SegmentGroups, ParentPairs] | None:
    """(name, segments, parents) of the standard set the labels follow, or None."""

def find_segment_map(path: StrPath) -> pathlib.Path | None:
    """The map beside a capture (<take>.segments.json, else segments.json), or None."""

def default_up_axis(path: StrPath) -> UpAxis:
    """The up axis a capture file is read with by default: "Y" for TRC, "Z" otherwise."""

def segment_labels(
    labels: Sequence[str],
    method: str = "auto",
    present: Sequence[bool] | None = None,
    map: MapParts | None = None,
) -> dict[str, Any]:
    """The segmentation policy on a take's labels: method auto, map,
    marker_set or prefix; present: marker seen in some frame; map: the map
    to use. A dict: method, source, segments, parents ((parent, child)),
    skipped, missing, unassigned, warnings."""

def segment_take(
    path: StrPath,
    labels: Sequence[str],
    method: str = "auto",
    present: Sequence[bool] | None = None,
    map: MapParts | None = None,
) -> dict[str, Any]:
    """As segment_labels for the take at path: with method auto and no map,
    the map beside the take is used when there is one."""

def segments_from_groups(
    method: str, source: str, groups: SegmentGroups, parents: ParentPairs, labels: Sequence[str]
) -> dict[str, Any]:
    """Segments the caller found itself (collections, bone parents) under
    the policy's rule: groups under MIN_MARKERS skipped with a warning."""

def check_fit_options(
    model: Model = "quadratic",
    frame: LocalFrame = "principal",
    volume: bool = True,
    bound: float = 0.5,
    max_iterations: int = 100,
    tolerance: float = 1e-06,
    regularization: float | None = None,
    weighted_iterations: int | None = None,
) -> None:
    """The core's one check of the fit options (FitOptions::validate), for
    callers that validate before fitting (the command line, the add-on):
    returns None, or raises ValueError with the core's message."""

def fit_defaults() -> dict[str, Any]:
    """The core's default fit options (model, frame, volume, bound,
    max_iterations, tolerance, regularization, weighted_iterations),
    bound_max, the exclusive upper limit of bound under the volume
    constraint, and reweight, the body fit's default per-marker weights
    (what ``fit_body(reweight="auto")`` takes: a ``ReweightKind`` or None)."""
