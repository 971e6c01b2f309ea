"""Shift monitor (issue 11): is today's induction a mixture of the training groups, and which mixture?

DRMARL is robust inside its ambiguity set, the mixtures ``sum_g w_g P_g`` of the training groups (eq. 7),
and promises nothing outside it. From the packages inducted so far today per (step, destination) the
monitor estimates the mixture weights ``w`` and tests "today is not such a mixture", every step.

**The table.** Steps are pooled into time blocks of ``ShiftConfig.block_steps`` steps, so the table the
monitor fits is (blocks so far) x destinations; the block being filled holds the steps seen so far. Pooling
keeps the per-step update cheap (the fit touches every cell seen today) and gives the test fewer, fuller
cells: the groups differ in destination mix and in slow wave timing, not step by step.

**Likelihood.** A day's counts are one multinomial in the scenario's volume mode (sim_node/induction.py):

* ``per_day``: the day holds ``V`` packages over all (step, destination) cells. Today's table so far plus
  one *future* cell (the ``V - N`` packages still to come, expected ``V (1 - share of the day so far)``) is an
  exact multinomial of ``V``; the future cell is what lets the fit see how busy the day has been so far (the
  groups' time profiles differ), and a day busier than ``V`` (its future count is clamped at 0) shows in the
  statistic.
* ``per_step``: every step holds exactly ``V`` packages; each block is its own multinomial and no future cell
  is needed (its expectation is the same under every group).

In both, each package is a draw from ``sum_g w_g p_g(cell)``, so the maximum-likelihood ``w`` on the simplex
is a concave maximisation, solved by an active-set Newton method warm-started from the previous step's
weights (EM, the textbook method, crawls here: neighbouring groups are close to collinear).

**Statistic.** The Poisson deviance ``2 sum [n log(n/m) - n + m]`` of the table (and the future cell) under
the fitted mixture ``m``: the likelihood-ratio statistic of "best mixture" against the saturated model. It
equals the multinomial G-statistic when the totals match, and it also grows when they do not (a day busier
than the training volume). Its null distribution changes through the day (more cells, fuller cells), so
``calibrate`` simulates in-set days with the project's own induction sampling and stores, per step, the
deviance's mean and standard deviation; the reported statistic is the deviance standardised by them, and the
threshold is the ``1 - alpha`` quantile of the day's maximum of that statistic over the simulated days.
A day is flagged from the first step its statistic exceeds the threshold (``flagged_since``): the
false-alarm rate per in-set day is then ``alpha``.

**In set** means an exact mixture, as the simulator draws a day of a group. Recorded days are not quite:
the synthetic history's days vary around their group's average (log-normal noise per destination, weekday
effects), and with 200,000 packages a day that is visible within the first hour; ``InSetDays.day_noise``
calibrates against such days instead, at the price of a slower alarm for small shifts.

Bad input (a count vector of the wrong size, negative or fractional counts, a step out of order, a day that
starts mid-way, a calibration made for other groups) raises ``ShiftInputError``, an ``InputError``; the
monitor's state is unchanged by a rejected update.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np
from scipy.linalg.lapack import dposv
from scipy.special import xlogy

from sim_node.errors import InputError
from sim_node.induction import GroupSet, InductionDistribution, VolumeMode

CALIBRATION_SEED = 910001  # calibration days: [CALIBRATION_SEED, day]; never a training, validation or test day
FORMAT = "chute_mapper.shift_calibration/1"


class ShiftInputError(InputError):
    """Bad input to the shift monitor; the message names the value."""


@dataclass(frozen=True)
class ShiftConfig:
    """How the monitor fits; a calibration holds the config it was made with."""

    block_steps: int = 6  # steps pooled into one time block (30 minutes on the large floor)
    max_iterations: int = 8  # Newton steps per update at most, warm-started from the previous step's weights
    tolerance: float = 0.5  # stop once a step's predicted log-likelihood gain is below this (deviance: 2x)
    min_expected: float = 1e-3  # floor of a cell's expectation: a package where no group sends any counts, finitely
    top: int = 3  # groups named in a reading

    def __post_init__(self) -> None:
        positive = self.min_expected > 0 and self.tolerance > 0
        if min(self.block_steps, self.max_iterations, self.top) < 1 or not positive:
            raise ShiftInputError(f"shift config: block_steps, max_iterations and top must be >= 1, min_expected and "
                                  f"tolerance > 0; got {self}")


@dataclass(frozen=True, eq=False)
class ShiftGroups:
    """The training groups as the monitor needs them: expected packages per (group, step, destination)."""

    expected: np.ndarray  # (G, T, D) float64
    mode: VolumeMode
    labels: tuple[str, ...]

    def __post_init__(self) -> None:
        e = np.asarray(self.expected, dtype=np.float64)
        if e.ndim != 3 or e.shape[0] < 1:
            raise ShiftInputError(f"shift groups: expected counts must be (groups, steps, destinations), got {e.shape}")
        if not np.all(np.isfinite(e)) or np.any(e < 0):
            raise ShiftInputError("shift groups: expected counts must be finite and >= 0")
        if self.mode not in ("per_step", "per_day"):
            raise ShiftInputError(f"shift groups: unknown volume mode {self.mode!r}")
        totals = e.sum(axis=2) if self.mode == "per_step" else e.sum(axis=(1, 2))
        if not np.allclose(totals, totals.flat[0], rtol=1e-6) or totals.flat[0] <= 0:
            unit = "every step of every group" if self.mode == "per_step" else "every group's day"
            raise ShiftInputError(f"shift groups ({self.mode}): {unit} must hold the same positive volume, "
                                  f"got {totals.min():g}..{totals.max():g}")
        if len(self.labels) != e.shape[0]:
            raise ShiftInputError(f"shift groups: {len(self.labels)} labels for {e.shape[0]} groups")
        e.setflags(write=False)
        object.__setattr__(self, "expected", e)
        object.__setattr__(self, "labels", tuple(self.labels))

    @staticmethod
    def of(groups: "GroupSet | ShiftGroups") -> "ShiftGroups":
        if isinstance(groups, ShiftGroups):
            return groups
        return ShiftGroups(groups.probs() * groups.volume, groups.mode, tuple(groups.labels))

    @staticmethod
    def from_probs(probs: np.ndarray, volume: int, mode: VolumeMode,
                   labels: Sequence[str] | None = None) -> "ShiftGroups":
        """From (G, T, D) probabilities (per step or per day, as ``InductionDistribution.probs``)."""
        p = np.asarray(probs, dtype=np.float64)
        names = tuple(labels) if labels is not None else tuple(f"group {g + 1}" for g in range(len(p)))
        return ShiftGroups(p * volume, mode, names)

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.expected.shape

    @property
    def volume(self) -> float:
        """Packages a day (per_day) or a step (per_step)."""
        return float(self.expected[0].sum() if self.mode == "per_day" else self.expected[0, 0].sum())

    def digest(self) -> str:
        h = hashlib.sha256(f"{self.mode}|{self.shape}|".encode())
        h.update(np.ascontiguousarray(self.expected).tobytes())
        return h.hexdigest()[:16]

    def distribution(self, weights: np.ndarray, name: str = "mixture") -> InductionDistribution:
        """The member ``sum_g w_g P_g`` of the ambiguity set, to draw days from."""
        e = np.tensordot(np.asarray(weights, dtype=np.float64), self.expected, axes=1)
        volume = int(round(self.volume))
        probs = e / e.sum(axis=1, keepdims=True) if self.mode == "per_step" else e / e.sum()
        return InductionDistribution(name, probs, volume, self.mode)


@dataclass(frozen=True)
class ShiftReading:
    """What the monitor knows after a step."""

    step: int
    weights: np.ndarray  # (G,) mixture weights on the simplex
    top_groups: tuple[tuple[int, str, float], ...]  # (0-based group, label, weight), heaviest first
    deviance: float  # raw statistic (see the module docstring)
    statistic: float  # the deviance standardised by the calibration's curve at this step
    threshold: float  # the calibrated threshold of ``statistic``
    out_of_set: bool  # statistic > threshold at this step
    flagged_since: int | None  # first step of today whose statistic exceeded the threshold (stays set)


class MixtureFit:
    """Today's table so far and the maximum-likelihood mixture weights (the estimator without the test).

    ``add(step, counts)`` takes steps 0, 1, ... in order and returns the deviance; ``weights`` is the fit.
    It checks no input (it is what calibration runs on simulated days): ``ShiftMonitor`` is the checked interface.
    """

    def __init__(self, groups: ShiftGroups, config: ShiftConfig):
        G, T, D = groups.shape
        self.groups, self.config = groups, config
        self.per_day = groups.mode == "per_day"
        self.n_blocks = math.ceil(T / config.block_steps)
        self._step_expected = np.ascontiguousarray(groups.expected.transpose(1, 2, 0))  # (T, D, G)
        self._volume = groups.volume
        cum = np.cumsum(groups.expected.sum(axis=2), axis=1)  # (G, T) expected packages up to the end of t
        self._future = np.ascontiguousarray(np.maximum(cum[:, -1:] - cum, 0.0).T)  # (T, G) still to come
        self.reset()

    def reset(self) -> None:
        G, _, D = self.groups.shape
        self.weights = np.full(G, 1.0 / G)
        self.counts = np.zeros((self.n_blocks, D))
        self.model = np.zeros((self.n_blocks, D, G))
        self.model32 = np.zeros((self.n_blocks, D, G), dtype=np.float32)  # the Hessian's copy (half the cost)
        self.nlogn = np.zeros(self.n_blocks)  # sum of n log n per block, for the deviance
        self.step = -1
        self.seen = 0.0
        self._hess: np.ndarray | None = None
        self._hess_total = 0.0

    def add(self, step: int, counts: np.ndarray) -> float:
        """Add a step's counts, refit (warm-started) and return the deviance."""
        b = step // self.config.block_steps
        self.counts[b] += counts
        self.model[b] += self._step_expected[step]
        self.model32[b] = self.model[b]
        self.nlogn[b] = float(xlogy(self.counts[b], self.counts[b]).sum())
        self.seen += float(counts.sum())
        self.step = step
        G = self.model.shape[2]
        n_f = max(self._volume - self.seen, 0.0) if self.per_day else 0.0
        cells = _Cells(self.counts[: b + 1].ravel(), self.model[: b + 1].reshape(-1, G),
                       self.model32[: b + 1].reshape(-1, G), self.config.min_expected, n_f,
                       self._future[step] if self.per_day else None)
        if step == 0 and cells.total > 0:  # start from the group that explains step 0 best (small support)
            self.weights = np.eye(G)[cells.best_group()]
        point = cells.at(self.weights)
        for i in range(self.config.max_iterations):
            # first the last fresh Hessian, scaled to today's packages, while they have grown by 10 % at most (it
            # changes slowly, and a fresh one costs more than the rest of the step); after that step, fresh ones
            recent = self._hess is not None and cells.total <= 1.1 * self._hess_total
            stale = self._hess * (cells.total / self._hess_total) if i == 0 and recent else None
            point, gain, hess = cells.newton(point, stale)
            if stale is None:
                self._hess, self._hess_total = hess, cells.total
            if gain < self.config.tolerance:
                break
        self.weights = point.w / point.w.sum()
        return cells.deviance(point, float(self.nlogn[: b + 1].sum()))


@dataclass(frozen=True)
class _Point:
    """Weights with the mixture's expectation of the cells (``a @ w``, the future cell's) and the log-likelihood."""

    w: np.ndarray
    m: np.ndarray
    m_f: float
    loglik: float


class _Cells:
    """The fit's cells: counts ``n`` (k,), expected packages per group ``a`` (k, G), and the future cell."""

    def __init__(self, n: np.ndarray, a: np.ndarray, a32: np.ndarray, eps: float, n_f: float = 0.0,
                 a_f: np.ndarray | None = None):
        self.n, self.a, self.a32, self.eps, self.n_f, self.a_f = n, a, a32, eps, n_f, a_f
        self.total = float(n.sum()) + n_f

    def at(self, w: np.ndarray) -> _Point:
        m = self.a @ w
        loglik = float(self.n @ np.log(np.maximum(m, self.eps)))
        m_f = float(self.a_f @ w) if self.a_f is not None else 0.0
        if self.n_f > 0:
            loglik += self.n_f * math.log(max(m_f, self.eps))
        return _Point(w, m, m_f, loglik)

    def best_group(self) -> int:
        loglik = self.n @ np.log(np.maximum(self.a, self.eps))
        if self.n_f > 0:
            loglik += self.n_f * np.log(np.maximum(self.a_f, self.eps))
        return int(np.argmax(loglik))

    def deviance(self, p: _Point, nlogn: float) -> float:
        """Poisson deviance 2 sum [n log(n/m) - n + m] (``nlogn``: sum n log n of the table); a package where
        m is 0 counts as if m were ``eps``."""
        nlogn += float(xlogy(self.n_f, self.n_f))
        return max(2.0 * (nlogn - p.loglik - self.total + float(p.m.sum()) + p.m_f), 0.0)

    def newton(self, p: _Point, hess: np.ndarray | None = None) -> tuple[_Point, float, np.ndarray]:
        """One Newton step on the simplex: (new point, the gain its quadratic model predicts, the Hessian used).

        Newton rather than EM: the groups are close to collinear (neighbouring weeks of one year), where EM
        needs thousands of iterations and Newton a handful. The step goes to the maximiser of the quadratic
        model on the simplex (so groups leave and enter the support in one step), with Armijo backtracking.
        ``hess`` (minus the Hessian) is computed here unless given.
        """
        mm = np.maximum(p.m, self.eps)
        grad = self.a.T @ (self.n / mm)
        if hess is None:
            s = self.a32 * (np.sqrt(self.n) / mm).astype(np.float32)[:, None]
            hess = (s.T @ s).astype(np.float64)
            if self.n_f > 0:
                hess += np.outer(self.a_f, self.a_f) * (self.n_f / max(p.m_f, self.eps) ** 2)
        if self.n_f > 0:
            grad += self.a_f * (self.n_f / max(p.m_f, self.eps))
        if self.total <= 0:
            return p, 0.0, hess
        d = _qp_on_simplex(p.w, grad, hess) - p.w
        slope = float(grad @ d)
        if slope <= 1e-12 * self.total:
            return p, 0.0, hess
        predicted, step = slope - 0.5 * float(d @ hess @ d), 1.0
        for _ in range(30):  # Armijo backtracking along d: every point of the segment is on the simplex
            trial = self.at(p.w + step * d)
            if trial.loglik >= p.loglik + 1e-4 * step * slope:
                return trial, (predicted if step == 1.0 else max(predicted, trial.loglik - p.loglik)), hess
            step *= 0.5
        return p, 0.0, hess


def _qp_on_simplex(w: np.ndarray, grad: np.ndarray, hess: np.ndarray) -> np.ndarray:
    """The maximiser v on the simplex of the quadratic model grad.(v - w) - (v - w).H.(v - w) / 2.

    A primal active-set method started from ``w`` on its support: solve on the support with the sum fixed;
    if a weight would go negative, move to where the first one reaches 0 and drop it; otherwise add the
    group off the support whose slope beats the multiplier, or stop (the KKT conditions hold). Once the day
    is under way the support rarely changes, and this is one or two small linear solves.
    """
    G = len(w)
    h = hess + (1e-6 * np.trace(hess) / G + 1e-12) * np.eye(G)  # a ridge above float32 rounding
    rhs = np.ones((G, 2))
    rhs[:, 0] = grad + h @ w  # the model is c.v - v.H.v / 2 + const, c = rhs[:, 0]
    on = w > 1e-10
    x = np.where(on, w, 0.0) / w[on].sum()
    for _ in range(4 * G):
        idx = np.flatnonzero(on)
        y = _solve_spd(h.take(idx, 0).take(idx, 1), rhs.take(idx, 0))
        mu = (y[:, 0].sum() - 1.0) / y[:, 1].sum()  # h_s v_s = c_s - mu, sum v_s = 1
        target = y[:, 0] - mu * y[:, 1]
        if target.min() < 0:  # walk towards it until the first weight reaches 0, and drop that group
            xs = x[idx]
            p = target - xs
            ratio = np.where(p < 0, xs / np.maximum(-p, 1e-300), np.inf)
            j = int(np.argmin(ratio))
            x[idx] = np.maximum(xs + min(1.0, float(ratio[j])) * p, 0.0)
            x[idx[j]], on[idx[j]] = 0.0, False
            x /= x.sum()
            continue
        x = np.zeros(G)
        x[idx] = target
        off = np.flatnonzero(~on)
        if off.size == 0:
            return x
        slope = rhs[off, 0] - h.take(off, 0).take(idx, 1) @ target
        j = int(np.argmax(slope))
        if slope[j] <= mu + 1e-9 * (abs(mu) + 1.0):
            return x
        on[off[j]] = True
    return x


def _solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for a symmetric positive definite ``a`` (LAPACK's Cholesky solver: a quarter of numpy's overhead)."""
    _, x, info = dposv(a, b)
    return x if info == 0 else np.linalg.solve(a, b)


def _top(weights: np.ndarray, labels: Sequence[str], k: int) -> tuple[tuple[int, str, float], ...]:
    order = np.argsort(-weights, kind="stable")[:k]
    return tuple((int(g), labels[g], float(weights[g])) for g in order)


# ---------------------------------------------------------------------------------------------- calibration
@dataclass(frozen=True)
class InSetDays:
    """How ``calibrate`` draws in-set days (``in_set_day``)."""

    pure_share: float = 0.5  # share of single-group days (the set's corners, where the training days are)
    concentration: float = 0.5  # symmetric Dirichlet of the other days' weights (< 1 favours a few groups)
    day_noise: float = 0.0  # log-normal noise per destination and day on the mixture (0: exact mixtures)

    def __post_init__(self) -> None:
        if not 0 <= self.pure_share <= 1 or not self.concentration > 0 or not self.day_noise >= 0:
            raise ShiftInputError(f"in-set days: pure_share must be in [0, 1], concentration > 0 and day_noise "
                                  f">= 0, got {self}")


@dataclass(frozen=True, eq=False)
class Calibration:
    """The null curve and threshold of the statistic, from simulated in-set days (see ``calibrate``)."""

    alpha: float  # chosen false-alarm rate per in-set day
    days: int  # simulated in-set days it was estimated from
    seed: int
    threshold: float  # the 1 - alpha quantile of the day's maximum standardised statistic
    center: np.ndarray  # (T,) mean deviance after each step on in-set days
    scale: np.ndarray  # (T,) its standard deviation
    config: ShiftConfig
    groups_digest: str  # ShiftGroups.digest() of the groups it was made for
    plan: InSetDays  # how the in-set days were drawn
    seconds: float = 0.0  # wall time it took

    def __post_init__(self) -> None:
        for name in ("center", "scale"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))

    @property
    def n_steps(self) -> int:
        return len(self.center)

    def deviance_threshold(self) -> np.ndarray:
        """(T,) the threshold in deviance units, step by step (for plots)."""
        return self.center + self.threshold * self.scale

    def to_dict(self) -> dict[str, Any]:
        """A plain mapping (YAML or JSON)."""
        out = {"format": FORMAT, **asdict(self)}
        out["center"] = [float(v) for v in self.center]
        out["scale"] = [float(v) for v in self.scale]
        return out

    @staticmethod
    def from_dict(data: Any, source: str = "shift calibration") -> "Calibration":
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            got = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise ShiftInputError(f"{source}: not a shift calibration (format {got!r}, expected {FORMAT!r})")
        body = {k: v for k, v in data.items() if k != "format"}
        names = {f for f in Calibration.__dataclass_fields__}
        missing, unknown = sorted(names - set(body) - {"seconds"}), sorted(set(body) - names)
        if missing or unknown:
            raise ShiftInputError(f"{source}: missing field(s) {missing}, unknown field(s) {unknown}")
        try:
            body["config"] = ShiftConfig(**body["config"])
            body["plan"] = InSetDays(**body["plan"])
            cal = Calibration(**body)
        except (TypeError, ValueError) as exc:
            raise ShiftInputError(f"{source}: {exc}") from None
        if cal.center.shape != cal.scale.shape or cal.center.ndim != 1 or not np.all(cal.scale > 0):
            raise ShiftInputError(f"{source}: center and scale must be one positive-scale value per step")
        return cal


def in_set_day(groups: GroupSet | ShiftGroups, seed: int, day: int,
               plan: InSetDays | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Day ``day`` of ``seed`` drawn from the ambiguity set: (weights (G,), counts (T, D)).

    The counts are the project's own induction sampling (``InductionDistribution.sample_day``) of the
    mixture, which is how the simulator draws a day of a group. ``plan.day_noise`` > 0 multiplies each
    destination's share by exp(N(0, day_noise)) first, as the synthetic history does to its recorded days
    (``HistoryConfig.day_noise_sigma``): such days are near the set, not in it.
    """
    plan = plan or InSetDays()
    sg = ShiftGroups.of(groups)
    G = sg.shape[0]
    rng = np.random.default_rng([int(seed), int(day)])
    if rng.random() < plan.pure_share:
        weights = np.eye(G)[rng.integers(G)]
    else:
        weights = rng.dirichlet(np.full(G, plan.concentration))
    dist = sg.distribution(weights, f"in-set day {day}")
    if plan.day_noise > 0:
        p = dist.probs * np.exp(rng.normal(0.0, plan.day_noise, dist.n_destinations))[None, :]
        p /= p.sum(axis=1, keepdims=True) if dist.mode == "per_step" else p.sum()
        dist = InductionDistribution(dist.name, p, dist.volume, dist.mode)
    return weights, dist.sample_day(rng)


def day_deviances(fit: MixtureFit, day_counts: np.ndarray) -> np.ndarray:
    """(T,) the deviance after each step of a whole day, from a fresh start (no input checks: simulated days)."""
    fit.reset()
    return np.array([fit.add(t, row) for t, row in enumerate(np.asarray(day_counts, dtype=np.float64))])


def calibrate(groups: GroupSet | ShiftGroups, alpha: float = 0.01, days: int = 2000, seed: int = CALIBRATION_SEED,
              config: ShiftConfig | None = None, plan: InSetDays | None = None) -> Calibration:
    """Calibrate the monitor by simulation so that a share ``alpha`` of in-set days is flagged.

    Runs the monitor over ``days`` simulated in-set days (``in_set_day`` with ``plan``), standardises the
    deviance after each step by its mean and standard deviation over the days, and sets the threshold to the
    1 - alpha quantile (the next order statistic up) of each day's maximum standardised statistic. ``days``
    must give at least 10 days above the threshold (``days * alpha >= 10``), or the quantile is a guess.
    """
    config, plan = config or ShiftConfig(), plan or InSetDays()
    if not 0 < alpha < 0.5:
        raise ShiftInputError(f"calibrate: alpha must be in (0, 0.5), got {alpha}")
    if days * alpha < 10:
        raise ShiftInputError(f"calibrate: {days} days give {days * alpha:g} false alarms at alpha={alpha}; "
                              f"use at least {math.ceil(10 / alpha)} days")
    sg = ShiftGroups.of(groups)
    start = time.perf_counter()
    fit = MixtureFit(sg, config)
    dev = np.stack([day_deviances(fit, in_set_day(sg, seed, d, plan)[1]) for d in range(days)])
    center, scale = dev.mean(axis=0), np.maximum(dev.std(axis=0, ddof=1), 1e-9)
    peak = ((dev - center) / scale).max(axis=1)
    threshold = float(np.quantile(peak, 1.0 - alpha, method="higher"))
    return Calibration(alpha, days, int(seed), threshold, center, scale, config, sg.digest(), plan,
                       time.perf_counter() - start)


# ---------------------------------------------------------------------------------------------- the monitor
class ShiftMonitor:
    """Today's mixture weights over the training groups and the in/out-of-set flag, step by step.

    ``update(step, counts)`` takes the step's new packages per destination (``/floor/induction``'s
    ``arrived``), steps 0, 1, ... in order; ``reset()`` starts a new day. Bad input raises ``ShiftInputError``
    and leaves the monitor as it was.
    """

    def __init__(self, groups: GroupSet | ShiftGroups, calibration: Calibration):
        self.groups = ShiftGroups.of(groups)
        if calibration.groups_digest != self.groups.digest():
            raise ShiftInputError(f"shift calibration was made for groups {calibration.groups_digest}, these are "
                                  f"{self.groups.digest()}: calibrate for these groups")
        if calibration.n_steps != self.groups.shape[1]:
            raise ShiftInputError(f"shift calibration covers {calibration.n_steps} steps, the groups have "
                                  f"{self.groups.shape[1]}")
        self.calibration = calibration
        self._fit = MixtureFit(self.groups, calibration.config)
        self.flagged_since: int | None = None

    def reset(self) -> None:
        self._fit.reset()
        self.flagged_since = None

    @property
    def next_step(self) -> int:
        return self._fit.step + 1

    def update(self, step: int, counts: Sequence[int] | np.ndarray) -> ShiftReading:
        x = self._check(step, counts)
        dev = self._fit.add(int(step), x)
        cal = self.calibration
        stat = float((dev - cal.center[step]) / cal.scale[step])
        out = stat > cal.threshold
        if out and self.flagged_since is None:
            self.flagged_since = int(step)
        w = self._fit.weights.copy()
        return ShiftReading(int(step), w, _top(w, self.groups.labels, cal.config.top), dev, stat, cal.threshold,
                            bool(out), self.flagged_since)

    def run_day(self, day_counts: np.ndarray) -> list[ShiftReading]:
        """A whole recorded day (T, D) from a fresh start."""
        self.reset()
        return [self.update(t, row) for t, row in enumerate(np.asarray(day_counts))]

    def _check(self, step: Any, counts: Any) -> np.ndarray:
        _, T, D = self.groups.shape
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)):
            raise ShiftInputError(f"shift monitor: step must be an integer, got {step!r}")
        if not 0 <= step < T:
            raise ShiftInputError(f"shift monitor: step {step} is outside the day's steps 0..{T - 1}")
        want = self.next_step
        if want >= T:
            raise ShiftInputError(f"shift monitor: step {step} after the day's last step {T - 1}; reset() starts a "
                                  f"new day")
        if step != want:
            if want == 0:
                why = f"the day starts mid-way (a day starts at step 0; steps 0..{step - 1} are missing)"
            elif step < want:
                why = f"it goes back (the last step was {want - 1})"
            else:
                why = f"steps {want}..{step - 1} are missing"
            raise ShiftInputError(f"shift monitor: got step {step}, expected {want}: {why}")
        try:
            x = np.asarray(counts, dtype=np.float64)
        except (TypeError, ValueError):
            raise ShiftInputError(f"shift monitor: step {step}: counts are not numbers ({counts!r:.80})") from None
        if x.shape != (D,):
            raise ShiftInputError(f"shift monitor: step {step}: counts are shaped {x.shape}, the groups have {D} "
                                  f"destinations, so ({D},) is needed")
        bad = ~np.isfinite(x) | (x < 0) | (x != np.round(x))
        if bad.any():
            d = int(np.argmax(bad))
            raise ShiftInputError(f"shift monitor: step {step}: destination {d} has {x[d]:g} packages; counts "
                                  f"must be non-negative integers")
        return x
