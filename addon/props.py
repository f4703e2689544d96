"""Scene-level settings and last results of QuadRig."""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

MODEL_ITEMS = [
    ("quadratic", "Quadratic", "Quadratic deformation model (soft tissue, Fayad et al.)"),
    ("weighted", "Weighted", "Quadratic model with per-marker weights"),
    ("rigid", "Rigid", "Rigid segments only (no deformation shape keys)"),
]
JOINT_ITEMS = [
    ("auto", "Auto", "Let the fit decide hinge or universal per joint"),
    ("hinge", "Hinge", "Every joint turns about one axis"),
    ("universal", "Universal", "Every joint is a ball joint"),
]
METHOD_ITEMS = [
    (
        "auto",
        "Auto",
        "Body where the marker labels follow a full-body marker set (Plug-in Gait, CMU, "
        "CGM 2), else Segments",
    ),
    ("segments", "Segments", "Every segment on its own, then joints between them (the paper)"),
    (
        "body",
        "Body",
        "One articulated skeleton over the take, its bones from the full-body marker set "
        "(Plug-in Gait, CMU, CGM 2) or from the segment structure: a connected armature",
    ),
]
# ``fit_body(reweight=)``: "NONE" is the unweighted body fit (reweight None).
# The default, "covariance", is the core's (quadrig.fit_defaults()["reweight"]);
# a test keeps them equal.
REWEIGHT_ITEMS = [
    ("NONE", "None", "Every marker counts the same in the skeleton fit"),
    (
        "covariance",
        "Covariance",
        "Refit the skeleton with a 3x3 weight per marker from its residuals in its bone's "
        "frame: a marker that slides with the skin along a direction counts less along it. "
        "A few more fits of the skeleton (the default)",
    ),
    (
        "scalar",
        "Scalar",
        "Refit the skeleton with one weight per marker from its residuals: markers that "
        "slide more count less. A few more fits of the skeleton",
    ),
    (
        "huber",
        "Huber",
        "Refit the skeleton with Huber weights per sample: frames where a marker is far "
        "off count less. A few more fits of the skeleton",
    ),
]
SEGMENTATION_ITEMS = [
    (
        "AUTO",
        "Auto",
        "Child collections, else bone parents, else the armature's segment map, else a "
        "standard marker set, else label prefixes",
    ),
    ("COLLECTIONS", "Collections", "Each child collection of the markers is a segment"),
    ("ARMATURE", "Bone Parents", "Markers parented to an armature bone: the bone is the segment"),
    ("MAP", "Segment Map", "The segment map given to a marker armature by From Map"),
    (
        "MARKER_SET",
        "Marker Set",
        "The segments of a standard marker set the labels follow (CGM 2, Plug-in Gait)",
    ),
    ("PREFIX", "Label Prefix", "R_thigh_M01 belongs to R_thigh (text before the last '_')"),
]
SOURCE_ITEMS = [
    ("COLLECTION", "Empties", "A collection of keyed marker empties"),
    ("ARMATURE", "Marker Armature", "An armature with one keyed bone per marker"),
]


def _is_armature(self, obj):
    return obj.type == "ARMATURE"


def _is_mesh(self, obj):
    return obj.type == "MESH" and not obj.get("quadrig_fit_id")


def _update_hinge_limits(self, context):
    from . import rigwriter

    for obj in bpy.data.objects:
        if obj.type == "ARMATURE" and obj.get(rigwriter.FIT_ID):
            rigwriter.set_hinge_limits(obj, self.enforce_hinge_limits)


class QuadrigSegmentItem(bpy.types.PropertyGroup):
    """One segment found by Find Segments (name is the segment name)."""

    parent: StringProperty(name="Parent")
    marker_count: IntProperty(name="Markers")
    markers: StringProperty(name="Marker Labels")
    warning: StringProperty(name="Warning")


class QuadrigSceneProps(bpy.types.PropertyGroup):
    source_kind: EnumProperty(name="Source", items=SOURCE_ITEMS, default="COLLECTION")
    source: PointerProperty(
        name="Markers",
        description="Collection whose empties are the markers",
        type=bpy.types.Collection,
    )
    source_armature: PointerProperty(
        name="Marker Armature",
        description="Armature whose bones are the markers (e.g. from the C3D importer add-on)",
        type=bpy.types.Object,
        poll=_is_armature,
    )
    segmentation: EnumProperty(name="Segments", items=SEGMENTATION_ITEMS, default="AUTO")
    model: EnumProperty(name="Model", items=MODEL_ITEMS, default="quadratic")
    method: EnumProperty(name="Skeleton", items=METHOD_ITEMS, default="auto")
    reweight: EnumProperty(
        name="Marker Weights",
        description="Per-marker weights of the Body skeleton fit",
        items=REWEIGHT_ITEMS,
        default="covariance",
    )
    volume: BoolProperty(
        name="Preserve Volume",
        description="Constrain the deformation to keep each segment's volume",
        default=True,
    )
    # Default and range are the core's (quadrig.fit_defaults, FitOptions::
    # validate: positive, below 1 with the volume constraint); a test keeps
    # them equal. The fit reports the core's message for a bound out of range.
    bound: FloatProperty(
        name="Bound",
        description="Bound on the deformation coefficients around rigid (the paper's ±0.5)",
        default=0.5,
        min=0.001,
        soft_max=0.99,
    )
    joint_types: EnumProperty(name="Joints", items=JOINT_ITEMS, default="auto")
    enforce_hinge_limits: BoolProperty(
        name="Enforce Hinge Limits",
        description=(
            "Turn on the Limit Rotation constraints of hinge bones. Off by default: the keyed "
            "motion is the measured one, and an active limit would move the bones away from it "
            "wherever the measured joint is not a perfect hinge"
        ),
        default=False,
        update=_update_hinge_limits,
    )
    hull_skin: BoolProperty(
        name="Hull Skin",
        description=(
            "Give each segment's mesh the convex hull of its rest-shape markers as faces; "
            "off: vertices only, one per marker (the shape keys are the same)"
        ),
        default=True,
    )
    export_gltf: BoolProperty(name="Export glTF", default=False)
    gltf_path: StringProperty(name="glTF File", subtype="FILE_PATH", default="//quadrig_rig.glb")
    # Bind Character (issue #15): binding.BindSettings, read by bind_ops.settings_of.
    bind_mesh: PointerProperty(
        name="Character",
        description="Mesh to bind to the rig",
        type=bpy.types.Object,
        poll=_is_mesh,
    )
    bind_rig: PointerProperty(
        name="Rig",
        description="Fitted armature to bind to (empty: the last fitted rig)",
        type=bpy.types.Object,
        poll=_is_armature,
    )
    bind_rest_current: BoolProperty(
        name="Rest at Current Frame",
        description="The mesh stands over the rig at the current frame (else at Rest Frame)",
        default=True,
    )
    bind_rest_frame: IntProperty(name="Rest Frame", default=1)
    bind_fit_extent: BoolProperty(
        name="Fit to Skeleton",
        description="Scale and move the mesh so that its box fits the skeleton's at the rest frame",
        default=False,
    )
    bind_compress: BoolProperty(
        name="Compress",
        description="Principal components of each segment's displacement instead of its 18 "
        "exact mode fields",
        default=True,
    )
    bind_energy: FloatProperty(
        name="Energy",
        description="Share of each segment's displacement energy the compressed keys keep",
        default=0.99,
        min=0.5,
        max=1.0,
    )
    bind_attenuate: BoolProperty(
        name="Attenuate Far Field",
        description="Fade the quadratic field beyond the markers' extent (no vertex moves more "
        "than the largest marker displacement of its segments)",
        default=True,
    )
    bind_gltf_path: StringProperty(
        name="Character glTF", subtype="FILE_PATH", default="//quadrig_character.glb"
    )
    # Find Segments results.
    segments: CollectionProperty(type=QuadrigSegmentItem)
    segments_index: IntProperty()
    segments_method: StringProperty()
    segments_unassigned: IntProperty()
    # Last fit.
    results_json: StringProperty(name="Results", default="")
    last_rig: StringProperty(name="Rig", default="")
    # Results of the last marker check, shown in the panel.
    marker_count: IntProperty(name="Markers", default=0)
    frame_count: IntProperty(name="Frames", default=0)
    missing_percent: FloatProperty(name="Missing", subtype="PERCENTAGE", default=0.0)
    core_version: StringProperty(name="Core version", default="")


_classes = (QuadrigSegmentItem, QuadrigSceneProps)


def register():
    for c in _classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.quadrig = PointerProperty(type=QuadrigSceneProps)


def unregister():
    del bpy.types.Scene.quadrig
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
