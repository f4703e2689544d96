"""quadrig.FitProgress and quadrig.Cancelled: polling fit_body from another
Python thread (the fit releases the GIL) and cancelling it."""

import threading
import time

import pytest
import quadrig


@pytest.fixture(scope="module")
def legs():
    """Two legs (5 segments) with soft tissue, long enough that a cancel lands
    while the segments are being fitted."""
    return quadrig.synthetic_chain(kind="legs", frames=800, soft_tissue_mm=12.0, noise=0.3, seed=11)


def _fit(legs, progress):
    return quadrig.fit_body(legs["positions"], legs["labels"], progress=progress)


class _Worker(threading.Thread):
    """fit_body in a thread; keeps the body or the exception."""

    def __init__(self, legs, progress):
        super().__init__(daemon=True)
        self.legs, self.progress = legs, progress
        self.body = self.error = None

    def run(self):
        try:
            self.body = _fit(self.legs, self.progress)
        except BaseException as e:  # noqa: BLE001 - handed to the test
            self.error = e


@pytest.fixture(scope="module")
def full(legs):
    """An uncancelled fit, polled from this thread while it runs."""
    p = quadrig.FitProgress()
    w = _Worker(legs, p)
    w.start()
    samples = []
    while w.is_alive():
        samples.append((p.fraction, p.segments_done, p.iterations, p.stage))
        time.sleep(0.001)
    w.join()
    return p, w, samples


def test_progress_reaches_the_totals(full):
    p, w, samples = full
    assert w.error is None
    body = w.body
    assert p.segments_total == len(body.segment_names) == 5
    assert p.segments_started == p.segments_done == 5
    assert p.joints_total == p.joints_done == len(body.joints) == 4
    assert p.stage == "done" and p.fraction == 1.0 and not p.cancelled
    # Every LM iteration of every segment was counted.
    lm = sum(body.segment(n)["iterations"] for n in body.segment_names)
    assert p.iterations == lm > 0
    assert p.segment in body.segment_names


def test_progress_is_polled_during_the_fit_and_monotone(full):
    _, _, samples = full
    # The poller ran while the core was fitting: fit_body released the GIL.
    assert any(s[3] in ("segments", "tree", "joints") for s in samples), samples[:3]
    for a, b in zip(samples, samples[1:], strict=False):
        assert b[0] >= a[0] and b[1] >= a[1] and b[2] >= a[2], (a, b)
    assert all(0.0 <= s[0] <= 1.0 for s in samples)


def test_cancel_from_another_thread(legs, full):
    full_iterations = full[0].iterations
    p = quadrig.FitProgress()
    w = _Worker(legs, p)
    w.start()
    # Cancel once the LM has begun somewhere: an event, not a time.
    while p.iterations == 0 and w.is_alive():
        time.sleep(0.001)
    p.cancel()
    at_cancel, done_at_cancel = p.iterations, p.segments_done
    w.join(60)
    assert not w.is_alive()
    assert isinstance(w.error, quadrig.Cancelled), w.error
    assert not isinstance(w.error, ValueError)
    assert "cancelled" in str(w.error)
    assert p.cancelled and p.stage == "cancelled"
    assert p.segments_done < p.segments_total == 5
    # Running segments stop after at most one more LM iteration each; far
    # less work than the uncancelled fit.
    running = p.segments_started - done_at_cancel
    assert p.iterations <= at_cancel + running
    assert 2 * p.iterations < full_iterations
    assert p.fraction < 1.0


def test_cancel_before_the_start(legs):
    p = quadrig.FitProgress()
    p.cancel()
    with pytest.raises(quadrig.Cancelled):
        _fit(legs, p)
    assert (p.segments_total, p.segments_started, p.iterations) == (5, 0, 0)
    # Bad input is reported as such, cancelled or not.
    with pytest.raises(ValueError, match="labels"):
        quadrig.fit_body(legs["positions"], legs["labels"][1:], progress=p)
    assert p.stage == "failed"


def test_fit_progress_object():
    p = quadrig.FitProgress()
    assert (p.segments_done, p.segments_total, p.fraction, p.stage) == (0, 0, 0.0, "idle")
    assert p.segment is None and not p.cancelled
    assert repr(p).startswith('FitProgress(stage="idle"')
    with pytest.raises(AttributeError):
        p.segments_done = 3
    with pytest.raises(TypeError):
        quadrig.fit_body(None, [], progress=object())
    assert issubclass(quadrig.Cancelled, Exception)
