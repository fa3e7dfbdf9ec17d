"""Response metrics of recorded error signals (pure numpy).

Definitions follow seed 002 (Modern Robotics ch. 11.2.1, error response): for an error
``e(t)`` starting at ``e0`` and tending to ``e_ss``,

* steady-state error ``e_ss``: the asymptotic error (here: the mean of the last samples);
* overshoot: ``|(e_min - e_ss) / (e0 - e_ss)| * 100 %``, ``e_min`` the extreme beyond ``e_ss``
  on the side opposite to ``e0`` (0 when the error never crosses ``e_ss``);
* 2 % settling time: the first time ``T`` such that ``|e(t) - e_ss| <= 0.02 |e0 - e_ss|`` for
  all ``t >= T``;
* rise time: time for ``e`` to cover 10 % to 90 % of ``e0 - e_ss``.

Arrays: ``t`` has shape ``(N,)`` (s, increasing); ``e`` has shape ``(N,)`` or ``(N, n)`` (one
column per joint). Results are floats for ``(N,)`` input and arrays of shape ``(n,)``
otherwise. Degenerate input (empty, non-finite, or a response that does not move) raises
``ValueError`` saying why.
"""

from dataclasses import dataclass

import numpy as np


def _errors(e, min_samples=1):
    e = np.asarray(e, dtype=float)
    if e.ndim not in (1, 2):
        raise ValueError(f'e must have shape (N,) or (N, n), got {e.shape}')
    if e.shape[0] < min_samples:
        raise ValueError(
            f'need at least {min_samples} sample(s) of the error, got {e.shape[0]}; '
            f'record the response before computing metrics')
    if e.size == 0:
        raise ValueError('e has no joints (shape (N, 0))')
    if not np.isfinite(e).all():
        raise ValueError('e contains NaN or inf; the run diverged or the log is corrupt')
    return e


def _time(t, e):
    t = np.asarray(t, dtype=float)
    if t.shape != (e.shape[0],):
        raise ValueError(f't must have shape ({e.shape[0]},) to match e, got {t.shape}')
    if not np.isfinite(t).all() or np.any(np.diff(t) <= 0):
        raise ValueError('t must be finite and strictly increasing')
    return t


def _columns(e):
    return e[:, None] if e.ndim == 1 else e


def _shape_out(values, e):
    values = np.asarray(values, dtype=float)
    return float(values[0]) if e.ndim == 1 else values


def _ess(e2, e_ss, tail):
    if e_ss is None:
        k = max(1, int(round(tail * e2.shape[0])))
        return e2[-k:].mean(axis=0)
    return np.broadcast_to(np.asarray(e_ss, dtype=float), (e2.shape[1],))


def _span(e2, ess):
    span = e2[0] - ess
    scale = np.maximum(1.0, np.abs(e2).max(axis=0))
    flat = np.abs(span) <= 1e-12 * scale
    if flat.any():
        cols = np.flatnonzero(flat).tolist()
        raise ValueError(
            f'the response of column(s) {cols} does not move from its initial value '
            f'(e0 == e_ss), so overshoot, settling and rise time are undefined; use '
            f'rms_error / max_error for such signals')
    return span


def steady_state_error(e, tail=0.05):
    """Steady-state error: mean of the last ``tail`` fraction of the samples (at least one).

    Parameters
    ----------
    e : array_like, shape (N,) or (N, n)
        Error samples.
    tail : float
        Fraction of the record treated as steady state, in (0, 1].

    Returns
    -------
    float or ndarray, shape (n,)
    """
    if not 0.0 < tail <= 1.0:
        raise ValueError(f'tail must be in (0, 1], got {tail}')
    e = _errors(e)
    return _shape_out(_ess(_columns(e), None, tail), e)


def overshoot(e, e_ss=None, tail=0.05):
    """Percent overshoot of an error response (seed 002 definition).

    Parameters
    ----------
    e : array_like, shape (N,) or (N, n)
        Error samples, starting at the initial error.
    e_ss : float or array_like, shape (n,), optional
        Steady-state error; estimated with ``steady_state_error(e, tail)`` when omitted.

    Returns
    -------
    float or ndarray, shape (n,)
        Percent (0 when the error never goes beyond ``e_ss``).
    """
    e = _errors(e, 2)
    e2 = _columns(e)
    ess = _ess(e2, e_ss, tail)
    span = _span(e2, ess)
    # signed progress beyond e_ss, on the side opposite to e0
    beyond = -((e2 - ess) * np.sign(span)).min(axis=0)
    return _shape_out(np.maximum(beyond, 0.0) / np.abs(span) * 100.0, e)


def settling_time(t, e, e_ss=None, tol=0.02, tail=0.05):
    """Settling time: first ``T`` with ``|e - e_ss| <= tol |e0 - e_ss|`` for all ``t >= T``.

    The crossing of the band is interpolated linearly between samples. Times are relative to
    ``t[0]``.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s, strictly increasing.
    e : array_like, shape (N,) or (N, n)
        Error samples.
    e_ss : float or array_like, shape (n,), optional
        Steady-state error (estimated when omitted).
    tol : float
        Band as a fraction of ``|e0 - e_ss|`` (0.02 = 2 %).

    Returns
    -------
    float or ndarray, shape (n,)
        Seconds; ``inf`` where the response has not settled by the last sample.
    """
    e = _errors(e, 2)
    t = _time(t, e)
    e2 = _columns(e)
    ess = _ess(e2, e_ss, tail)
    band = tol * np.abs(_span(e2, ess))
    dist = np.abs(e2 - ess) - band
    out = np.empty(e2.shape[1])
    for j in range(e2.shape[1]):
        outside = np.flatnonzero(dist[:, j] > 0)
        if outside.size == 0:
            out[j] = 0.0
            continue
        k = outside[-1]
        if k == e2.shape[0] - 1:
            out[j] = np.inf
            continue
        d0, d1 = dist[k, j], dist[k + 1, j]
        out[j] = t[k] + (t[k + 1] - t[k]) * d0 / (d0 - d1) - t[0]
    return _shape_out(out, e)


def rise_time(t, e, e_ss=None, low=0.1, high=0.9, tail=0.05):
    """Rise time: from covering ``low`` to covering ``high`` of ``e0 - e_ss`` (10-90 %).

    Returns
    -------
    float or ndarray, shape (n,)
        Seconds (interpolated); ``inf`` if ``high`` is never reached.
    """
    if not 0.0 <= low < high <= 1.0:
        raise ValueError(f'need 0 <= low < high <= 1, got low={low}, high={high}')
    e = _errors(e, 2)
    t = _time(t, e)
    e2 = _columns(e)
    ess = _ess(e2, e_ss, tail)
    progress = (e2[0] - e2) / _span(e2, ess)
    out = np.empty(e2.shape[1])
    for j in range(e2.shape[1]):
        times = []
        for level in (low, high):
            idx = np.flatnonzero(progress[:, j] >= level)
            if idx.size == 0:
                times.append(np.inf)
            elif idx[0] == 0:
                times.append(t[0])
            else:
                k = idx[0]
                p0, p1 = progress[k - 1, j], progress[k, j]
                times.append(t[k - 1] + (t[k] - t[k - 1]) * (level - p0) / (p1 - p0))
        out[j] = times[1] - times[0]
    return _shape_out(out, e)


def rms_error(e):
    """Root-mean-square error per column, same unit as ``e``."""
    e = _errors(e)
    return _shape_out(np.sqrt(np.mean(_columns(e) ** 2, axis=0)), e)


def max_error(e):
    """Largest absolute error per column, same unit as ``e``."""
    e = _errors(e)
    return _shape_out(np.abs(_columns(e)).max(axis=0), e)


@dataclass
class StepMetrics:
    """Metrics of one error response (floats, or arrays of shape (n,) per joint).

    Attributes
    ----------
    steady_state_error : float or ndarray
        Same unit as the error.
    overshoot : float or ndarray
        Percent.
    settling_time : float or ndarray
        2 % settling time, s (inf if not settled).
    rise_time : float or ndarray
        10-90 % rise time, s.
    rms : float or ndarray
        RMS error.
    max_abs : float or ndarray
        Largest absolute error.
    """

    steady_state_error: object
    overshoot: object
    settling_time: object
    rise_time: object
    rms: object
    max_abs: object


def step_metrics(t, e, e_ss=None, tol=0.02, tail=0.05):
    """Compute all ``StepMetrics`` of an error response (see the module docstring)."""
    e = _errors(e, 2)
    if e_ss is None:
        e_ss = steady_state_error(e, tail)
    return StepMetrics(
        steady_state_error=e_ss,
        overshoot=overshoot(e, e_ss),
        settling_time=settling_time(t, e, e_ss, tol),
        rise_time=rise_time(t, e, e_ss),
        rms=rms_error(e),
        max_abs=max_error(e),
    )


class RunningMetrics:
    """Incremental tracking metrics, cheap enough to update every control cycle.

    Keeps per-joint sums in preallocated buffers (no allocation per update after the first).

    Parameters
    ----------
    n : int, optional
        Number of joints (taken from the first update when omitted). A sample of another
        size restarts the metrics at that size.

    Attributes
    ----------
    count : int
        Number of updates since the last reset.
    """

    def __init__(self, n=None):
        self.n = n
        self.reset()

    def reset(self):
        """Forget all samples."""
        self.count = 0
        if self.n is None:
            self._sum_sq = self._max = self._sat = self._tmp = None
        else:
            self._alloc(self.n)

    def _alloc(self, n):
        self.n = n
        self._sum_sq = np.zeros(n)
        self._max = np.zeros(n)
        self._sat = np.zeros(n, dtype=np.int64)
        self._tmp = np.empty(n)

    def update(self, error, saturated=None):
        """Add one sample.

        Parameters
        ----------
        error : array_like, shape (n,)
            Tracking error of this cycle.
        saturated : bool or array_like of bool, shape (n,), optional
            Whether the command was saturated (per joint, or one flag for all).
        """
        e = np.asarray(error, dtype=float)
        size = e.shape[0] if e.ndim else 1
        if self._sum_sq is None or size != self.n:
            # First sample, or the error changed size (a task law replaced a joint law).
            self.count = 0
            self._alloc(size)
        np.multiply(e, e, out=self._tmp)
        self._sum_sq += self._tmp
        np.abs(e, out=self._tmp)
        np.maximum(self._max, self._tmp, out=self._max)
        if saturated is not None:
            np.add(self._sat, saturated, out=self._sat, casting='unsafe')
        self.count += 1

    def _need(self):
        if self.count == 0:
            raise ValueError('no samples yet: call update() at least once before reading')

    @property
    def rms(self):
        """RMS error per joint, ndarray (n,)."""
        self._need()
        return np.sqrt(self._sum_sq / self.count)

    @property
    def rms_norm(self):
        """RMS of the error norm, ``sqrt(mean |e|^2)``, float."""
        self._need()
        return float(np.sqrt(self._sum_sq.sum() / self.count))

    @property
    def max_abs(self):
        """Largest absolute error per joint, ndarray (n,)."""
        self._need()
        return self._max.copy()

    @property
    def saturation_fraction(self):
        """Fraction of updates with a saturated command, per joint, ndarray (n,)."""
        self._need()
        return self._sat / self.count

    def summary(self):
        """Plain-Python dict of the metrics (for logs and JSON)."""
        return {'count': self.count, 'rms': self.rms.tolist(), 'rms_norm': self.rms_norm,
                'max_abs': self.max_abs.tolist(),
                'saturation_fraction': self.saturation_fraction.tolist()}
