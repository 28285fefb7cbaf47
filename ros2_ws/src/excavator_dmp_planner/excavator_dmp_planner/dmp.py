"""Dynamical Movement Primitives (Pastor et al. 2009), numpy only.

One shared phase ``s`` drives ``n_dims`` transformation systems (default x, y, z [m]
and q [rad]):

    tau v' = K (g - x) - D v - K (g - x0) s + K f(s)
    tau x' = v
    tau s' = -alpha s
    f(s)   = sum_i w_i psi_i(s) s / sum_i psi_i(s),   psi_i(s) = exp(-h_i (s - c_i)^2)

Learning inverts the transformation system on each demonstration,

    f_target(s) = (tau^2 x'' + D tau x') / K - (g - x) + (g - x0) s,

and fits the weights by locally weighted regression (LWR), pooling the samples of all
demonstrations of one primitive.

Planning without obstacles is vectorised: ``s(t) = exp(-alpha t / tau)`` is closed form,
so the forcing input is known for every sample in advance and each dimension is a
linear time-invariant second-order system with a known input.  It is integrated with the
exact discretisation of that system under a first-order hold of the input, and the
resulting linear recurrence is solved with cumulative sums (see ``_ExactIntegrator``).

Unless stated otherwise: positions are in the input's units (m, rad), times in s,
velocities are physical velocities dx/dt (not the scaled ``v = tau x'``).
"""

from dataclasses import dataclass, field
from functools import lru_cache
import math
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from .demo import Demo, preprocess

ArrayLike = Union[float, Sequence[float], np.ndarray]

DEFAULT_DIMS = ('x', 'y', 'z', 'q')
# Number of position dimensions (x, y, z) that obstacle coupling acts on.
POSITION_DIMS = 3
# e^-30 ~ 1e-13: keeps r^-j within the float range in one block of the cumsum solution.
_MAX_DECAY_PER_BLOCK = 30.0
_QUADRATURE_NODES = 12


def _finite_positive(name: str, value: float, unit: str = '') -> float:
    """Return value as float, raising ValueError unless it is finite and > 0."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number > 0{unit}, got {value!r}.') from None
    if not math.isfinite(number) or number <= 0.0:
        raise ValueError(f'{name} must be a finite number > 0{unit}, got {value!r}.')
    return number


def _vector(name: str, value: ArrayLike, dims: Sequence[str]) -> np.ndarray:
    """Return value as a finite float vector with one entry per dimension."""
    n = len(dims)
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f'{name} must be {n} numbers ({", ".join(dims)}), got {value!r}.') from None
    if array.shape != (n,):
        raise ValueError(
            f'{name} must have shape ({n},), one value per dimension '
            f'({", ".join(dims)}); got shape {array.shape}.')
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        names = ', '.join(dims[i] for i in bad)
        raise ValueError(f'{name} contains NaN or inf in dimension(s) {names}; '
                         f'expected finite numbers, got {array.tolist()}.')
    return array


def _tolerance(name: str, value: ArrayLike, dims: Sequence[str]) -> np.ndarray:
    """Return a per-dimension positive tolerance from a scalar or a vector."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(len(dims), float(array))
    array = _vector(name, array, dims)
    if np.any(array <= 0.0):
        raise ValueError(f'{name} must be > 0 in every dimension, got {array.tolist()}.')
    return array


def basis_functions(n_basis: int, alpha: float,
                    width_factor: float = 3.0) -> Tuple[np.ndarray, np.ndarray]:
    """Return (centers, widths) of Gaussians spaced evenly in time.

    c_i = exp(-alpha i / (n - 1)) and h_i = width_factor / (c_{i+1} - c_i)^2, the last
    width copying the previous one.  With the default 3, neighbouring kernels cross at
    exp(-3/4) = 0.47 of their peak; the classic 1 (crossing at 0.78) smooths the
    forcing term so much that a 4 s loading motion is reproduced only to ~8 mm RMS.
    """
    centers = np.exp(-alpha * np.arange(n_basis) / (n_basis - 1))
    spacing = -np.diff(centers)
    widths = np.empty(n_basis)
    widths[:-1] = width_factor / spacing ** 2
    widths[-1] = widths[-2]
    return centers, widths


@lru_cache(maxsize=16)
def _basis(n_basis: int, alpha: float, width_factor: float) -> Tuple[np.ndarray, np.ndarray]:
    """Memoised basis_functions for fit (read-only arrays; a DMP keeps copies)."""
    centers, widths = basis_functions(n_basis, alpha, width_factor)
    centers.setflags(write=False)
    widths.setflags(write=False)
    return centers, widths


def _dim_names(dims: Sequence[str]) -> List[str]:
    """dims as a list of str, raising ValueError unless non-empty and unique."""
    names = [str(d) for d in dims]
    if not names or len(set(names)) != len(names):
        raise ValueError(f'dims must be non-empty, unique names, got {list(dims)!r}.')
    return names


def _kernels(s: np.ndarray, centers: np.ndarray, widths: np.ndarray,
             normalised: bool = True) -> np.ndarray:
    """Gaussian activations psi (n_basis x len(s)).

    The exponent -h (s - c)^2 is expanded as -h c^2 + 2 h c s - h s^2 and formed by one
    matrix product (rounding error ~1e-16 h c^2, i.e. ~1e-13 here).  It is clipped at
    -80 (e^-80 = 2e-35, irrelevant next to any kernel sum) because np.exp is many times
    slower on results that underflow.  normalised: shift each sample's exponents so the
    largest activation is 1; f only uses psi / sum(psi), which the shift leaves unchanged,
    and without it every kernel underflows far below the last centre (t >> tau).  The
    regression needs the unshifted activations.
    """
    coeffs = np.stack([-widths * centers * centers, 2.0 * widths * centers, -widths], axis=1)
    exponent = coeffs @ np.stack([np.ones_like(s), s, s * s])
    if normalised:
        exponent -= exponent.max(axis=0)
    np.maximum(exponent, -80.0, out=exponent)
    return np.exp(exponent, out=exponent)


def _forcing_from_kernels(psi: np.ndarray, s: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Return the forcing term f (n_dims x len(s)) from precomputed activations."""
    forcing = weights @ psi
    forcing *= s / psi.sum(axis=0)
    return forcing


# Learning evaluates a kernel only where psi_i >= e^-50 = 2e-22 (see _KernelBand).
_KERNEL_CUT = 50.0


class _KernelBand:
    """Unnormalised activations psi_i(s_k) of a demo's samples s_k = exp(coef k), banded.

    Kernel i is evaluated only in the band of samples where psi_i >= e^-50 (within
    sqrt(50 / h_i) = 4.1 kernel spacings of c_i), and is 0 outside it.  Learning then
    takes n_basis x L exponentials instead of n_basis x n_samples (np.exp is most of its
    cost); with 10 % rest padding L = 188 of 1100 samples for 50 kernels on 1000 samples,
    93 of 605 for the planner's 100 kernels on 550.  A left-out sample would add at most
    2e-22 of psi_i's peak to the regression's sums, far below their rounding error: the
    weights are those of the dense regression to ~1e-14 (test_dmp_learning.py compares
    them).  Within a band the exponent -h (s - c)^2 is formed directly (the dense
    _kernels expands it, with ~1e-13 rounding) and clipped at the cut against np.exp's
    slow path for results that underflow.

    The centres are evenly spaced in time, and so are the bands: kernel i's band lies in
    the window of L samples that starts at start + i stride.  The windows index a padded
    sample range [first, first + width) (first <= 0), whose samples outside the demo
    take no part in the sums.
    """

    def __init__(self, coef: float, n_samples: int, centers: np.ndarray,
                 widths: np.ndarray) -> None:
        """Evaluate the bands for phases s_k = exp(coef k), k < n_samples (coef < 0)."""
        n_basis = centers.shape[0]
        last = n_samples - 1
        # Narrow kernels (width_factor > 50) reach at least their neighbours' centres, so
        # that every sample of the demo lies in some band.
        cut = max(_KERNEL_CUT, float(np.max(widths[:-1] * np.diff(centers) ** 2)))
        # The samples where s_k = c_i + reach_i and c_i - reach_i (beyond the end of the
        # demo where c_i - reach_i <= 0), one more on each side against rounding.
        reach = np.sqrt(cut / widths)
        lo = np.ceil(np.log(centers + reach) / coef) - 1.0
        hi = np.floor(np.log(np.maximum(centers - reach, 1e-300)) / coef) + 1.0
        slope = 0.5 * (lo[-1] + hi[-1] - lo[0] - hi[0]) / max(1, n_basis - 1)
        np.minimum(hi, last, out=hi)
        np.minimum(np.maximum(lo, 0.0, out=lo), hi, out=lo)
        # The window stride: the integer next to the slope that needs the shorter windows.
        strides = np.array([max(0, math.floor(slope)), max(0, math.ceil(slope))], dtype=float)
        shift = np.multiply.outer(strides, np.arange(n_basis))
        starts = (lo - shift).min(axis=1)
        lengths = (hi - shift).max(axis=1) - starts + 1.0
        best = int(np.argmin(lengths))
        self.stride, self.length = int(strides[best]), int(lengths[best])
        start = int(starts[best])
        self.first = min(0, start)
        self.width = max(n_samples, start + (n_basis - 1) * self.stride + self.length)
        self.width -= self.first
        self.n_basis, self.n_samples = n_basis, n_samples
        self.offset = start - self.first  # where window 0 starts in the padded range
        phase = np.exp(coef * np.arange(self.first, self.first + self.width))
        # The demo's phases, bit for bit np.exp(coef * np.arange(n_samples)).
        self.s = phase[-self.first:n_samples - self.first]
        exponent = self._windows(phase) - centers[:, None]
        exponent *= exponent
        exponent *= -widths[:, None]
        np.maximum(exponent, -cut, out=exponent)
        self.values = np.exp(exponent, out=exponent)  # (n_basis, L)

    def _windows(self, padded: np.ndarray) -> np.ndarray:
        """Read-only view (..., n_basis, L) of the windows of a C-contiguous (..., width)."""
        item = padded.itemsize
        view = np.ndarray(padded.shape[:-1] + (self.n_basis, self.length), padded.dtype,
                          buffer=padded, offset=self.offset * item,
                          strides=padded.strides[:-1] + (self.stride * item, item))
        view.flags.writeable = False
        return view

    def padded_rows(self, count: int) -> Tuple[np.ndarray, np.ndarray]:
        """A zero (count, width) array and its view (count, n_samples) on the demo."""
        padded = np.zeros((count, self.width))
        return padded, padded[:, -self.first:self.n_samples - self.first]

    def sums(self, padded: np.ndarray) -> np.ndarray:
        """sum_k psi_ik rows[r, k] (count x n_basis) for padded rows (count, width)."""
        return np.einsum('ij,rij->ri', self.values, self._windows(padded))

    def dense(self, count: int) -> np.ndarray:
        """psi (n_basis x count) of the first count samples, 0 outside the bands."""
        n_basis, length = self.values.shape
        row = self.width + self.stride
        # Row i of this skewed view starts i (width + stride) into the buffer: at column
        # offset + i stride of row i of the dense (n_basis, width) matrix.
        buffer = np.zeros(self.offset + n_basis * row)
        buffer[self.offset:].reshape(n_basis, row)[:, :length] = self.values
        psi = buffer[:n_basis * self.width].reshape(n_basis, self.width)
        return psi[:, -self.first:count - self.first]


@dataclass
class DMPConfig:
    """Meta-parameters of a primitive.

    n_basis: Gaussians per dimension (>= 2).
    K: spring constant [1/s^2 at tau = 1 s]; the stiffness in real time is K / tau^2.
    D: damping [1/s at tau = 1 s]; None gives critical damping 2 sqrt(K).
    alpha: phase decay; s(tau) = exp(-alpha) (alpha = 4 -> s(tau) = 0.018).
    width_factor: kernel widths h_i = width_factor / (c_{i+1} - c_i)^2 (see
        basis_functions).
    rest_padding: virtual samples at rest in g appended to each demo for the regression,
        as a fraction of its duration.  The demonstrator holds g after the motion; without
        them the last kernels are fitted only where the demo still creeps towards g while
        s is tiny, f/s there is far from (g - x0), and the plan drifts away from g after
        tau for about as long as the motion itself.  0 disables.
    ridge: added to the LWR denominators so that an unvisited kernel gets w = 0.
    """

    n_basis: int = 50
    K: float = 100.0
    D: Optional[float] = None
    alpha: float = 4.0
    width_factor: float = 3.0
    rest_padding: float = 0.1
    ridge: float = 1e-10

    def __post_init__(self) -> None:
        """Validate the values and fill in D."""
        if isinstance(self.n_basis, bool) or not isinstance(self.n_basis, (int, np.integer)):
            raise ValueError(f'n_basis must be an integer >= 2, got {self.n_basis!r}.')
        if self.n_basis < 2:
            raise ValueError(f'n_basis must be an integer >= 2, got {self.n_basis!r}.')
        self.n_basis = int(self.n_basis)
        self.K = _finite_positive('K', self.K, ' [1/s^2]')
        if self.D is None:
            self.D = 2.0 * math.sqrt(self.K)
        self.D = _finite_positive('D', self.D, ' [1/s]')
        self.alpha = _finite_positive('alpha', self.alpha)
        self.width_factor = _finite_positive('width_factor', self.width_factor)
        for name in ('rest_padding', 'ridge'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be a finite number >= 0, '
                                 f'got {getattr(self, name)!r}.')
            setattr(self, name, value)


@dataclass
class Plan:
    """A planned trajectory sampled every dt from t = 0.

    reached: True when the plan ends within pos_tol of g and below vel_tol in every
    dimension (by the dynamics alone); False when it was cut at max_duration.
    overshoot: per dimension, the largest distance travelled beyond g along the
    direction of motion sign(g - x0) (0 if it never passes g).  For a dimension with
    g == x0 there is no direction; there it is max |x - g| for t >= tau.
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    reached: bool
    overshoot: np.ndarray
    x0: np.ndarray
    g: np.ndarray
    tau: float

    @property
    def final_error(self) -> np.ndarray:
        """Absolute distance of the last sample from the goal, per dimension."""
        return np.abs(self.pos[-1] - self.g)


@dataclass
class DMPState:
    """State of an executing primitive for the step interface.

    x: position (n_dims,); v: velocity dx/dt (n_dims,) [units/s]; s: phase;
    t: time since start [s]; x0: start position, used by the -K (g - x0) s term;
    acc: acceleration at this state (zeros before the first step).
    """

    x: np.ndarray
    v: np.ndarray
    s: float
    t: float
    x0: np.ndarray
    acc: np.ndarray = field(default=None)

    def __post_init__(self) -> None:
        """Fill in a zero acceleration when none is given."""
        if self.acc is None:
            self.acc = np.zeros_like(np.asarray(self.x, dtype=float))


@dataclass(frozen=True)
class SphereObstacle:
    """A sphere (radius 0: a point) in the x, y, z dimensions [m]."""

    center: np.ndarray
    radius: float = 0.0

    def __post_init__(self) -> None:
        """Validate centre and radius."""
        center = _vector('obstacle center', self.center, DEFAULT_DIMS[:POSITION_DIMS])
        radius = float(self.radius)
        if not math.isfinite(radius) or radius < 0.0:
            raise ValueError(f'obstacle radius must be a finite number >= 0 [m], '
                             f'got {self.radius!r}.')
        object.__setattr__(self, 'center', center)
        object.__setattr__(self, 'radius', radius)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance from points (..., 3) to the surface [m] (< 0 inside)."""
        return np.linalg.norm(np.asarray(points) - self.center, axis=-1) - self.radius


def point_obstacle(center: ArrayLike) -> SphereObstacle:
    """Return a point obstacle (a sphere of radius 0)."""
    return SphereObstacle(np.asarray(center, dtype=float), 0.0)


@dataclass(frozen=True)
class ObstacleCoupling:
    """Dynamic potential field of Park, Hoffmann and Schaal (2008), per obstacle.

        U = lam (-cos theta)^beta |v| / p    for cos theta < 0 (moving towards it),
        U = 0                                otherwise,
        coupling acceleration = -grad_x U    (added to x'' of x, y, z only)

    theta is the angle between the velocity v and r = x - o (from the obstacle centre o
    to the point), p the distance to the sphere surface [m].

    lam [m^2/s]: strength; at 2 m/s heading straight at an obstacle 1 m away the field
        decelerates by 2 lam m/s^2.  With the default 10, a bucket moving at 3-3.7 m/s
        along the synthetic loading swing keeps >= 0.3 m from a 0.5-1 m sphere placed on
        its path (peak acceleration ~13 m/s^2 during the evasion; smaller lam gives less
        clearance and no smaller peak, because the evasion then starts later).
    beta: sharpness in the angle (Park et al. use 2): a larger beta ignores obstacles
        that are passed sideways.
    min_distance [m]: p is clamped to at least this, so the field stays finite on and
        inside the surface.
    max_acceleration [m/s^2]: cap on the norm of the total coupling so that a plan that
        grazes an obstacle cannot blow up the integration.
    """

    lam: float = 10.0
    beta: float = 2.0
    min_distance: float = 0.05
    max_acceleration: float = 50.0

    def __post_init__(self) -> None:
        """Validate the parameters."""
        for name, unit in (('lam', ' [m^2/s]'), ('beta', ''), ('min_distance', ' [m]'),
                           ('max_acceleration', ' [m/s^2]')):
            object.__setattr__(self, name, _finite_positive(name, getattr(self, name), unit))

    def acceleration(self, x: np.ndarray, v: np.ndarray,
                     obstacles: Sequence[SphereObstacle]) -> np.ndarray:
        """Return the coupling x'' (3,) at position x (3,) and velocity v (3,) [m/s^2]."""
        total = np.zeros(3)
        speed = math.sqrt(float(v @ v))
        if speed < 1e-9:
            return total
        v_hat = v / speed
        for obstacle in obstacles:
            total += self._one(x - obstacle.center, obstacle.radius, v_hat, speed)
        norm = math.sqrt(float(total @ total))
        if norm > self.max_acceleration:
            total *= self.max_acceleration / norm
        return total

    def _one(self, r: np.ndarray, radius: float, v_hat: np.ndarray,
             speed: float) -> np.ndarray:
        """-grad_x U for one obstacle, r = x - o."""
        dist = math.sqrt(float(r @ r))
        if dist < 1e-9:
            return np.zeros(3)
        r_hat = r / dist
        cos_theta = float(v_hat @ r_hat)
        if cos_theta >= 0.0:
            return np.zeros(3)
        p = max(dist - radius, self.min_distance)
        grad_cos = (v_hat - cos_theta * r_hat) / dist
        neg_cos = -cos_theta
        # U = lam speed (-c)^beta / p; d/dx of (-c)^beta = -beta (-c)^(beta-1) grad c.
        grad_u = self.lam * speed * (
            -self.beta * neg_cos ** (self.beta - 1.0) * grad_cos / p
            - neg_cos ** self.beta * r_hat / p ** 2)
        return -grad_u


def _validate_obstacles(obstacles: Optional[Sequence[SphereObstacle]],
                        n_dims: int) -> List[SphereObstacle]:
    """Return obstacles as a list, checking types and that x, y, z exist."""
    if obstacles is None:
        return []
    if isinstance(obstacles, SphereObstacle):
        obstacles = [obstacles]
    result = list(obstacles)
    for item in result:
        if not isinstance(item, SphereObstacle):
            raise ValueError(f'obstacles must be SphereObstacle objects (use '
                             f'point_obstacle() for points), got {type(item).__name__}.')
    if result and n_dims < POSITION_DIMS:
        raise ValueError(f'obstacle avoidance needs the first {POSITION_DIMS} dimensions '
                         f'to be x, y, z; this primitive has only {n_dims}.')
    return result


_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(_QUADRATURE_NODES)


def _hold_gains(lam: complex, dt: float) -> Tuple[complex, complex]:
    """First-order-hold gains of m' = lam m + u over one step dt.

    m_{k+1} = e^{lam dt} m_k + gain0 u_k + gain1 u_{k+1} is exact for u linear in the
    step; the integrals are done by Gauss-Legendre quadrature (exact to rounding here).
    """
    rho = 0.5 * dt * (_GAUSS_NODES + 1.0)
    weights = 0.5 * dt * _GAUSS_WEIGHTS * np.exp(lam * rho)
    return complex(weights @ (rho / dt)), complex(weights @ (1.0 - rho / dt))


class _FirstOrder:
    """Vectorised solution of m_{k+1} = r m_k + b_k with r = e^{lam dt}, |r| < 1.

    m_k = r^k m_0 + r^(k-1) sum_{j<k} r^-j b_j: one cumulative sum.  The powers are
    tabulated on first use up to the needed length (at most a block, so |r^-j| < e^30).
    """

    def __init__(self, lam: complex, dt: float) -> None:
        """Precompute r and the first-order-hold gains."""
        self.real = abs(complex(lam).imag) == 0.0
        self.lam_dt = (complex(lam).real if self.real else complex(lam)) * dt
        self.r = np.exp(self.lam_dt)
        self.gain0, self.gain1 = _hold_gains(self.lam_dt / dt, dt)
        if self.real:
            self.gain0, self.gain1 = self.gain0.real, self.gain1.real
        self._tabs = (np.empty(0), np.empty(0))

    def _tables(self, length: int) -> Tuple[np.ndarray, np.ndarray]:
        """Return (r^(k-1), r^-k) for k < at least length.

        Integrators are shared between threads (see _integrator); the pair is replaced
        in one assignment so a reader never sees tables of different lengths.
        """
        tabs = self._tabs
        if tabs[0].shape[0] < length:
            idx = np.arange(length, dtype=float)
            tabs = (np.exp(self.lam_dt * (idx - 1.0)), np.exp(-self.lam_dt * idx))
            self._tabs = tabs
        return tabs

    def run(self, m0: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Values (d, L) from m0 (d,) and inputs b (d, L - 1)."""
        length = b.shape[1] + 1
        pow_prev, grow = self._tables(length)
        out = np.empty((b.shape[0], length), dtype=b.dtype)
        out[:, 0] = 0.0
        np.multiply(b, grow[:length - 1], out=out[:, 1:])
        np.cumsum(out[:, 1:], axis=1, out=out[:, 1:])
        out += (self.r * m0)[:, None]
        out *= pow_prev[:length]
        return out

    def hold_input(self, u: np.ndarray) -> np.ndarray:
        """b_k = gain0 u_k + gain1 u_{k+1} for u (d, L)."""
        return self.gain0 * u[:, :-1] + self.gain1 * u[:, 1:]


class _ExactIntegrator:
    """Exact discretisation of tau^2 x'' + D tau x' + K x = u(t), per dimension.

    The input u is held first-order (linear between samples), which is exact for
    piecewise linear u.  Critical damping (double root -a) is written as the cascade
    y = x' + a x, y' = -a y + u / tau^2, x' = -a x + y: two scalar first-order
    recurrences solved by cumulative sums.  Otherwise the two (possibly complex)
    modes are decoupled.  Long horizons are split into blocks (see _FirstOrder).
    """

    def __init__(self, K: float, D: float, tau: float, dt: float) -> None:
        """Precompute the gains for one (tau, dt); power tables are built on first use."""
        self.dt = dt
        self.scale = 1.0 / tau ** 2
        stiffness = K / tau ** 2
        damping = D / tau
        disc = damping ** 2 - 4.0 * stiffness
        self.critical = abs(disc) <= 1e-6 * 4.0 * stiffness
        if self.critical:
            self.a = 0.5 * damping
            self.lam = np.array([-self.a, -self.a])
            decay = self.a
        else:
            root = np.sqrt(complex(disc))
            self.lam = np.array([(-damping + root) / 2.0, (-damping - root) / 2.0])
            decay = float(np.max(-self.lam.real))
        self.max_block = max(2, int(_MAX_DECAY_PER_BLOCK / (decay * dt)))
        if self.critical:
            self._setup_cascade()
        else:
            self.modes = [_FirstOrder(lam, dt) for lam in self.lam]
            # Modal inputs: V^-1 B with V = [[1, 1], [lam1, lam2]], B = [0, 1 / tau^2].
            self.mode_in = np.array([-1.0, 1.0]) / (self.lam[1] - self.lam[0]) * self.scale

    def _setup_cascade(self) -> None:
        """Gains of the y and x recurrences of the critically damped cascade."""
        dt, a = self.dt, self.a
        self.first = _FirstOrder(-a, dt)
        # x_{k+1} = r x_k + r dt y_k + cx0 u_k + cx1 u_{k+1} (exact for linear u).
        rho = 0.5 * dt * (_GAUSS_NODES + 1.0)
        weights = 0.5 * dt * _GAUSS_WEIGHTS * rho * np.exp(-a * rho) * self.scale
        self.cx0 = float(weights @ (rho / dt))
        self.cx1 = float(weights @ (1.0 - rho / dt))
        self.y_gain0 = self.first.gain0 * self.scale
        self.y_gain1 = self.first.gain1 * self.scale
        self.r_dt = self.first.r * dt

    def solve(self, x0: np.ndarray, v0: np.ndarray,
              u: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (d, L) for inputs u (d, L) from x0, v0 (d,)."""
        length = u.shape[1]
        pos = np.empty_like(u)
        vel = np.empty_like(u)
        start = 0
        while True:
            stop = min(length, start + self.max_block)
            pos[:, start:stop], vel[:, start:stop] = self._block(x0, v0, u[:, start:stop])
            if stop == length:
                return pos, vel
            x0, v0 = pos[:, stop - 1], vel[:, stop - 1]
            start = stop - 1

    def _block(self, x0: np.ndarray, v0: np.ndarray,
               u: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """One block of at most max_block samples."""
        if u.shape[1] == 1:
            return x0[:, None].copy(), v0[:, None].copy()
        if self.critical:
            y = self.first.run(v0 + self.a * x0,
                               self.y_gain0 * u[:, :-1] + self.y_gain1 * u[:, 1:])
            bx = self.r_dt * y[:, :-1] + self.cx0 * u[:, :-1] + self.cx1 * u[:, 1:]
            pos = self.first.run(x0, bx)
            vel = y - self.a * pos
        else:
            m0 = np.linalg.solve(np.array([[1.0, 1.0], self.lam]), np.stack([x0, v0]))
            modes = [mode.run(m0[i], mode.hold_input(u) * self.mode_in[i])
                     for i, mode in enumerate(self.modes)]
            pos = (modes[0] + modes[1]).real
            vel = (self.lam[0] * modes[0] + self.lam[1] * modes[1]).real
        # The first sample is the initial condition; keep it free of rounding.
        pos[:, 0], vel[:, 0] = x0, v0
        return pos, vel


@lru_cache(maxsize=64)
def _integrator(K: float, D: float, tau: float, dt: float) -> _ExactIntegrator:
    """Memoised _ExactIntegrator: it depends on these four numbers only."""
    return _ExactIntegrator(K, D, tau, dt)


def _overshoot(pos: np.ndarray, t: np.ndarray, x0: np.ndarray, g: np.ndarray,
               tau: float) -> np.ndarray:
    """Per-dimension overshoot as documented on Plan."""
    direction = np.sign(g - x0)
    beyond = np.max(direction * (pos - g), axis=0)
    result = np.maximum(beyond, 0.0)
    still = direction == 0.0
    if np.any(still):
        late = pos[t >= tau - 1e-12]
        late = late if late.size else pos[-1:]
        result[still] = np.max(np.abs(late[:, still] - g[still]), axis=0)
    return result


def _converged_index(pos: np.ndarray, vel: np.ndarray, g: np.ndarray,
                     pos_tol: np.ndarray, vel_tol: np.ndarray, first: int) -> int:
    """First sample >= first (pos, vel: n_dims x L) within tolerance and at rest, or -1."""
    ok = np.all(np.abs(pos[:, first:] - g[:, None]) <= pos_tol[:, None], axis=0)
    ok &= np.all(np.abs(vel[:, first:]) <= vel_tol[:, None], axis=0)
    hits = np.flatnonzero(ok)
    return int(first + hits[0]) if hits.size else -1


class DMP:
    """A learned primitive: weights (n_dims x n_basis) plus its meta-parameters.

    Attributes: weights, centers, widths, K, D, alpha, tau (mean demo duration [s]),
    x0 and g (first demo), demo_x0s and demo_gs (all demos), dims, fit_rms (per-dim
    RMS error of the reproduction of the first demo), fit_rms_demos (the same for every
    demo), n_samples (demo samples used by the regression), name and info (set by the
    library: sources, created, metadata, ...).  After fit(), fit_rms and fit_rms_demos
    are computed on first access (one reproduction per demo, ~0.3 ms for 1000 samples)
    and cached.
    """

    def __init__(self, weights: np.ndarray, centers: np.ndarray, widths: np.ndarray,
                 K: float, D: float, alpha: float, tau: float, x0: ArrayLike,
                 g: ArrayLike, dims: Sequence[str] = DEFAULT_DIMS,
                 demo_x0s: Optional[Sequence[ArrayLike]] = None,
                 demo_gs: Optional[Sequence[ArrayLike]] = None,
                 fit_rms: Optional[ArrayLike] = None, n_samples: int = 0) -> None:
        """Build a primitive from its parameters, validating shapes and values."""
        dims = _dim_names(dims)
        n = len(dims)
        centers = self._finite_array('centers', centers, None)
        n_basis = centers.shape[0]
        widths = self._finite_array('widths', widths, (n_basis,))
        weights = self._finite_array('weights', weights, (n, n_basis))
        x0, g = _vector('x0', x0, dims), _vector('g', g, dims)
        self._set(dims, weights, centers, widths, _finite_positive('K', K, ' [1/s^2]'),
                  _finite_positive('D', D, ' [1/s]'), _finite_positive('alpha', alpha),
                  _finite_positive('tau', tau, ' [s]'), x0, g,
                  [_vector('demo x0', v, dims) for v in (demo_x0s or [x0])],
                  [_vector('demo g', v, dims) for v in (demo_gs or [g])],
                  [np.full(n, np.nan) if fit_rms is None
                   else self._finite_array('fit_rms', fit_rms, (n,))], int(n_samples))

    def _set(self, dims: List[str], weights: np.ndarray, centers: np.ndarray,
             widths: np.ndarray, K: float, D: float, alpha: float, tau: float,
             x0: np.ndarray, g: np.ndarray, demo_x0s: List[np.ndarray],
             demo_gs: List[np.ndarray], fit_rms_demos: Optional[List[np.ndarray]],
             n_samples: int) -> None:
        """Assign the attributes from values already checked (by __init__ or fit)."""
        self.dims = dims
        self.weights, self.centers, self.widths = weights, centers, widths
        self.K, self.D, self.alpha, self.tau = K, D, alpha, tau
        self.x0, self.g = x0, g
        self.demo_x0s, self.demo_gs = demo_x0s, demo_gs
        # None: computed on first access from _pending_fit (see fit_rms_demos).
        self._fit_rms_demos = fit_rms_demos
        self._pending_fit: List[Tuple[Demo, float, _KernelBand]] = []
        self.n_samples = n_samples
        self.name = ''
        self.info: Dict[str, object] = {}

    @staticmethod
    def _finite_array(name: str, value: ArrayLike,
                      shape: Optional[Tuple[int, ...]]) -> np.ndarray:
        """Float copy of value, checked for shape (1-D if None) and finiteness."""
        array = np.array(value, dtype=float)
        if shape is None and array.ndim != 1:
            raise ValueError(f'{name} must be a 1-D array, got shape {array.shape}.')
        if shape is not None and array.shape != shape:
            raise ValueError(f'{name} must have shape {shape}, got {array.shape}.')
        if not np.all(np.isfinite(array)):
            raise ValueError(f'{name} contains NaN or inf; expected finite numbers.')
        return array

    @property
    def fit_rms_demos(self) -> List[np.ndarray]:
        """Per-dim RMS reproduction error of every demo (NaN if unknown)."""
        if self._fit_rms_demos is None:
            self._fit_rms_demos = [self._reproduction_rms(*item) for item in self._pending_fit]
            self._pending_fit = []
        return self._fit_rms_demos

    @property
    def fit_rms(self) -> np.ndarray:
        """Per-dim RMS reproduction error of the first demo [input units]."""
        return self.fit_rms_demos[0]

    @property
    def n_dims(self) -> int:
        """Number of transformation systems."""
        return len(self.dims)

    @property
    def n_basis(self) -> int:
        """Number of Gaussians per dimension."""
        return self.centers.shape[0]

    # ------------------------------------------------------------------ learning
    @classmethod
    def fit(cls, demos: Sequence[Union[Demo, Tuple[np.ndarray, np.ndarray]]],
            dims: Sequence[str] = DEFAULT_DIMS, config: Optional[DMPConfig] = None,
            preprocess_kwargs: Optional[dict] = None) -> 'DMP':
        """Learn one primitive from one or more demonstrations.

        demos: Demo objects (uniformly sampled, from demo.preprocess) or (t, Y) pairs
        with t (T,) [s] and Y (T x n_dims); pairs go through demo.preprocess with
        preprocess_kwargs.  Each demo is normalised by its own tau, x0 and g; all
        samples are pooled in one locally weighted regression.
        """
        config = config if config is not None else DMPConfig()
        if not isinstance(config, DMPConfig):
            raise ValueError(f'config must be a DMPConfig, got {type(config).__name__}.')
        dims = _dim_names(dims)
        prepared = _prepare_demos(demos, len(dims), preprocess_kwargs or {})
        centers, widths = _basis(config.n_basis, config.alpha, config.width_factor)
        sums, durations, pending = None, [], []
        for demo in prepared:
            tau, kernels, demo_sums = _regression_sums(demo, config, centers, widths)
            sums = demo_sums if sums is None else sums + demo_sums
            durations.append(tau)
            pending.append((demo, tau, kernels))
        # Per kernel i: w_i = sum psi_i s f_target / (sum psi_i s^2 + ridge), every dim.
        weights = sums[:-1] / (sums[-1] + config.ridge)
        if not np.isfinite(weights).all():
            raise ValueError('weights contains NaN or inf; expected finite numbers.')
        # The demos are finite (preprocess or _check_demo), the config was checked when it
        # was made (and is checked again here in case it was changed since): no __init__.
        dmp = cls.__new__(cls)
        dmp._set(dims, weights, centers.copy(), widths.copy(),
                 _finite_positive('K', config.K, ' [1/s^2]'),
                 _finite_positive('D', config.D, ' [1/s]'),
                 _finite_positive('alpha', config.alpha),
                 _finite_positive('tau', sum(durations) / len(durations), ' [s]'),
                 prepared[0].pos[0].copy(), prepared[0].pos[-1].copy(),
                 [d.pos[0].copy() for d in prepared], [d.pos[-1].copy() for d in prepared],
                 None, sum(d.t.shape[0] for d in prepared))
        # The reproductions reuse the regression's kernels; they run on first access.
        dmp._pending_fit = pending
        return dmp

    def _reproduction_rms(self, demo: Demo, tau: float,
                          kernels: _KernelBand) -> np.ndarray:
        """Per-dim RMS of the plan x0 -> g (demo's tau) against the demo samples."""
        dt = float(demo.t[1] - demo.t[0])
        x0, g = demo.pos[0], demo.pos[-1]
        count = demo.t.shape[0]
        s, psi = kernels.s[:count], kernels.dense(count)
        u = self._input(x0, g, s, _forcing_from_kernels(psi, s, self.weights))
        pos = self._integrator(tau, dt).solve(x0, np.zeros_like(x0), u)[0]
        return np.sqrt(np.mean((pos.T - demo.pos) ** 2, axis=0))

    def _input(self, x0: np.ndarray, g: np.ndarray, s: np.ndarray,
               forcing: np.ndarray) -> np.ndarray:
        """Return the input u = K (g - (g - x0) s + f), f and u as (n_dims, len(s))."""
        forcing -= np.multiply.outer(g - x0, s)
        forcing += g[:, None]
        forcing *= self.K
        return forcing

    # ------------------------------------------------------------------ forcing
    def forcing(self, s: ArrayLike) -> np.ndarray:
        """f(s) for phases s: shape (n_dims,) for a scalar, (len(s), n_dims) otherwise."""
        s_arr = np.atleast_1d(np.asarray(s, dtype=float))
        psi = _kernels(s_arr, self.centers, self.widths)
        result = _forcing_from_kernels(psi, s_arr, self.weights).T
        return result[0] if np.ndim(s) == 0 else result

    def phase(self, t: ArrayLike, tau: Optional[float] = None) -> np.ndarray:
        """s(t) = exp(-alpha t / tau)."""
        tau = self.tau if tau is None else _finite_positive('tau', tau, ' [s]')
        return np.exp(-self.alpha * np.asarray(t, dtype=float) / tau)

    def _integrator(self, tau: float, dt: float) -> _ExactIntegrator:
        """Return the exact integrator for (tau, dt), shared by primitives with same K, D."""
        return _integrator(self.K, self.D, tau, dt)

    # ------------------------------------------------------------------ planning
    def plan(self, x0: ArrayLike, g: ArrayLike, tau: Optional[float] = None,
             dt: float = 0.01, pos_tol: ArrayLike = 1e-3, vel_tol: ArrayLike = 5e-3,
             max_duration: Optional[float] = None,
             obstacles: Optional[Sequence[SphereObstacle]] = None,
             coupling: Optional[ObstacleCoupling] = None,
             earliest: float = 1.0) -> Plan:
        """Plan from x0 to g, sampled every dt, until converged or max_duration.

        Like sniekum/dmp's GetDMPPlan, the plan runs at least until earliest x tau (1: tau)
        and then until every dimension is within pos_tol of g and |velocity| <= vel_tol
        (scalars or per-dimension arrays, units and units/s).  It is cut at max_duration
        (default 3 tau) with reached=False if that never happens.  The last sample is the
        integrated state, never snapped to g.  With obstacles the step interface is used
        (slower); without, the whole plan is vectorised.  earliest < 1 suits a plan that
        finish() completes: a demonstration's trimmed tail (the machine settling) is still
        part of tau.
        """
        if not (math.isfinite(earliest) and 0.0 < earliest <= 1.0):
            raise ValueError(f'earliest must be within (0, 1], got {earliest}.')
        x0 = _vector('x0', x0, self.dims)
        g = _vector('g', g, self.dims)
        tau, dt, max_duration = self._timing(tau, dt, max_duration)
        pos_tol = _tolerance('pos_tol', pos_tol, self.dims)
        vel_tol = _tolerance('vel_tol', vel_tol, self.dims)
        obstacles = _validate_obstacles(obstacles, self.n_dims)
        if obstacles:
            return self._rollout(x0, lambda _t: g, tau, dt, pos_tol, vel_tol,
                                 max_duration, obstacles, coupling or ObstacleCoupling(),
                                 earliest=earliest)
        return self._plan_vectorised(x0, g, tau, dt, pos_tol, vel_tol, max_duration, earliest)

    def _timing(self, tau: Optional[float], dt: float,
                max_duration: Optional[float]) -> Tuple[float, float, float]:
        """Validate tau, dt and max_duration (default 3 tau)."""
        tau = self.tau if tau is None else _finite_positive('tau', tau, ' [s]')
        dt = _finite_positive('dt', dt, ' [s]')
        if dt > tau / 10.0:
            raise ValueError(f'dt must be at most tau / 10 = {tau / 10.0:g} s so that the '
                             f'motion is resolved, got dt = {dt:g} s.')
        if max_duration is None:
            max_duration = 3.0 * tau
        max_duration = _finite_positive('max_duration', max_duration, ' [s]')
        if max_duration < tau * (1.0 - 1e-9):
            raise ValueError(f'max_duration must be >= tau = {tau:g} s, '
                             f'got {max_duration:g} s.')
        return tau, dt, max_duration

    def _plan_vectorised(self, x0: np.ndarray, g: np.ndarray, tau: float, dt: float,
                         pos_tol: np.ndarray, vel_tol: np.ndarray,
                         max_duration: float, earliest: float = 1.0) -> Plan:
        """Closed-form plan, computed block by block until convergence."""
        integrator = self._integrator(tau, dt)
        n_max = int(math.floor(max_duration / dt + 1e-9)) + 1
        k_min = min(n_max - 1, int(math.ceil(earliest * tau / dt - 1e-9)))
        # Most plans settle soon after tau; later blocks are computed only when needed.
        stop = min(n_max, k_min + int(math.ceil(0.25 * tau / dt)) + 1)
        extra = max(2, int(math.ceil(0.5 * tau / dt)))
        pieces: List[Tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        x_start, v_start = x0, np.zeros_like(x0)
        start, end = 0, -1
        while True:
            s = np.exp((-self.alpha * dt / tau) * np.arange(start, stop))
            psi = _kernels(s, self.centers, self.widths)
            u = self._input(x0, g, s, _forcing_from_kernels(psi, s, self.weights))
            pos, vel = integrator.solve(x_start, v_start, u)
            first = 0 if start == 0 else 1
            pieces.append((pos[:, first:], vel[:, first:], u[:, first:]))
            hit = _converged_index(pos, vel, g, pos_tol, vel_tol, max(0, k_min - start))
            if hit >= 0:
                end = start + hit
                break
            if stop >= n_max:
                break
            x_start, v_start = pos[:, -1], vel[:, -1]
            start, stop = stop - 1, min(n_max, stop - 1 + extra)
        return self._assemble(pieces, end, x0, g, tau, dt)

    def _assemble(self, pieces: List[Tuple[np.ndarray, np.ndarray, np.ndarray]], end: int,
                  x0: np.ndarray, g: np.ndarray, tau: float, dt: float) -> Plan:
        """Join the blocks, cut at the converged sample and add accelerations."""
        if len(pieces) == 1:
            pos, vel, u = pieces[0]
        else:
            pos, vel, u = (np.concatenate([p[i] for p in pieces], axis=1) for i in range(3))
        count = end + 1 if end >= 0 else pos.shape[1]
        pos, vel, u = pos[:, :count].T, vel[:, :count].T, u[:, :count].T
        acc = (u - self.K * pos - (self.D * tau) * vel) / tau ** 2
        t = dt * np.arange(count)
        return Plan(t, np.ascontiguousarray(pos), np.ascontiguousarray(vel), acc, end >= 0,
                    _overshoot(pos, t, x0, g, tau), x0, g, tau)

    # ------------------------------------------------------------------ stepping
    def start(self, x0: ArrayLike) -> DMPState:
        """Return the initial state: at rest in x0, phase 1, t = 0."""
        x0 = _vector('x0', x0, self.dims)
        return DMPState(x0.copy(), np.zeros_like(x0), 1.0, 0.0, x0.copy())

    def step(self, state: DMPState, g: ArrayLike, dt: float, tau: Optional[float] = None,
             obstacles: Optional[Sequence[SphereObstacle]] = None,
             coupling: Optional[ObstacleCoupling] = None) -> DMPState:
        """Advance state by dt towards goal g (which may change between calls).

        Classical RK4 on (x, x'), with the phase advanced in closed form; sub-steps keep
        the internal step at most 10 ms (2.5 ms with obstacles).
        """
        if not isinstance(state, DMPState):
            raise ValueError(f'state must be a DMPState (from DMP.start), '
                             f'got {type(state).__name__}.')
        x = _vector('state.x', state.x, self.dims)
        v = _vector('state.v', state.v, self.dims)
        x0 = _vector('state.x0', state.x0, self.dims)
        s = float(state.s)
        if not math.isfinite(s) or not 0.0 <= s <= 1.0:
            raise ValueError(f'state.s must be a phase in [0, 1], got {state.s!r}.')
        g = _vector('g', g, self.dims)
        tau = self.tau if tau is None else _finite_positive('tau', tau, ' [s]')
        dt = _finite_positive('dt', dt, ' [s]')
        obstacles = _validate_obstacles(obstacles, self.n_dims)
        coupling = coupling or ObstacleCoupling()
        return self._step(DMPState(x, v, s, float(state.t), x0), g, dt, tau,
                          obstacles, coupling)

    def _step(self, state: DMPState, g: np.ndarray, dt: float, tau: float,
              obstacles: List[SphereObstacle], coupling: ObstacleCoupling) -> DMPState:
        """Unchecked RK4 step used by step() and the rollout loop."""
        max_h = 0.0025 if obstacles else 0.01
        n_sub = max(1, int(math.ceil(dt / max_h - 1e-9)))
        h = dt / n_sub
        decay_half = math.exp(-0.5 * self.alpha * h / tau)
        x, v, s = state.x, state.v, state.s

        def accel(xi: np.ndarray, vi: np.ndarray, si: float) -> np.ndarray:
            return self._acceleration(xi, vi, si, g, state.x0, tau, obstacles, coupling)

        for _ in range(n_sub):
            s_mid = s * decay_half
            s_end = s_mid * decay_half
            k1v = accel(x, v, s)
            k2x, k2v = v + 0.5 * h * k1v, accel(x + 0.5 * h * v, v + 0.5 * h * k1v, s_mid)
            k3x = v + 0.5 * h * k2v
            k3v = accel(x + 0.5 * h * k2x, k3x, s_mid)
            k4x = v + h * k3v
            k4v = accel(x + h * k3x, k4x, s_end)
            x = x + h / 6.0 * (v + 2.0 * k2x + 2.0 * k3x + k4x)
            v = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            s = s_end
        acc = accel(x, v, s)
        return DMPState(x, v, s, state.t + dt, state.x0, acc)

    def _acceleration(self, x: np.ndarray, v: np.ndarray, s: float, g: np.ndarray,
                      x0: np.ndarray, tau: float, obstacles: List[SphereObstacle],
                      coupling: ObstacleCoupling) -> np.ndarray:
        """Return x'' of the transformation system plus obstacle coupling on x, y, z."""
        psi = np.exp(-self.widths * (s - self.centers) ** 2)
        total = psi.sum()
        f = self.weights @ psi * (s / total) if total > 1e-250 else self.forcing(s)
        acc = self.K * (g - x - (g - x0) * s + f) - self.D * tau * v
        acc /= tau * tau
        if obstacles:
            acc[:POSITION_DIMS] += coupling.acceleration(
                x[:POSITION_DIMS], v[:POSITION_DIMS], obstacles)
        return acc

    def rollout(self, x0: ArrayLike, goal_fn: Callable[[float], ArrayLike],
                tau: Optional[float] = None, dt: float = 0.01, pos_tol: ArrayLike = 1e-3,
                vel_tol: ArrayLike = 5e-3, max_duration: Optional[float] = None,
                obstacles: Optional[Sequence[SphereObstacle]] = None,
                coupling: Optional[ObstacleCoupling] = None) -> Plan:
        """Step from x0 with a goal goal_fn(t) that may move; same stop rule as plan().

        The returned Plan's g and overshoot refer to the goal at the last sample.
        """
        x0 = _vector('x0', x0, self.dims)
        tau, dt, max_duration = self._timing(tau, dt, max_duration)
        pos_tol = _tolerance('pos_tol', pos_tol, self.dims)
        vel_tol = _tolerance('vel_tol', vel_tol, self.dims)
        obstacles = _validate_obstacles(obstacles, self.n_dims)
        return self._rollout(x0, goal_fn, tau, dt, pos_tol, vel_tol, max_duration,
                             obstacles, coupling or ObstacleCoupling())

    def _rollout(self, x0: np.ndarray, goal_fn: Callable[[float], ArrayLike], tau: float,
                 dt: float, pos_tol: np.ndarray, vel_tol: np.ndarray, max_duration: float,
                 obstacles: List[SphereObstacle], coupling: ObstacleCoupling,
                 earliest: float = 1.0) -> Plan:
        """Python-loop rollout shared by plan(obstacles=...) and rollout()."""
        n_max = int(math.floor(max_duration / dt + 1e-9)) + 1
        k_min = int(math.ceil(earliest * tau / dt - 1e-9))
        state = self.start(x0)
        goal = _vector('goal_fn(0)', goal_fn(0.0), self.dims)
        state.acc = self._acceleration(state.x, state.v, 1.0, goal, x0, tau,
                                       obstacles, coupling)
        pos, vel, acc = [state.x], [state.v], [state.acc]
        reached = False
        for k in range(1, n_max):
            goal = _vector('goal_fn(t)', goal_fn(k * dt), self.dims)
            state = self._step(state, goal, dt, tau, obstacles, coupling)
            pos.append(state.x)
            vel.append(state.v)
            acc.append(state.acc)
            if (k >= k_min and np.all(np.abs(state.x - goal) <= pos_tol)
                    and np.all(np.abs(state.v) <= vel_tol)):
                reached = True
                break
        pos_a = np.array(pos)
        t = dt * np.arange(pos_a.shape[0])
        return Plan(t, pos_a, np.array(vel), np.array(acc), reached,
                    _overshoot(pos_a, t, x0, goal, tau), x0, goal, tau)


def finish(plan: Plan, duration: float) -> Plan:
    """The plan with a quintic blend from its last sample to its goal at rest appended.

    A DMP approaches its goal exponentially: its last kernels and the -K (g - x0) s term decay
    with the phase (time constant tau / alpha), so the last centimetre of a large move takes
    about as long as the move itself (a 6 m, 5.5 s load reaches 1 cm from its goal at 5.3 s
    and 1 mm only at 10 s). Planned until it is near its goal (a loose pos_tol and vel_tol),
    then finished with this blend, a plan ends at the goal at rest, at once. The blend starts
    with the plan's last position, velocity and acceleration and ends at g with zero velocity
    and acceleration (a quintic per dimension: continuous acceleration, no jerk spikes), over
    duration [s] (rounded up to whole dt steps). reached is True, overshoot is recomputed.
    """
    duration = _finite_positive('duration', duration, ' s')
    if len(plan.t) < 2:
        raise ValueError('a plan needs at least 2 samples to be finished')
    dt = float(plan.t[1] - plan.t[0])
    steps = max(1, int(math.ceil(duration / dt - 1e-9)))
    T = steps * dt
    p0, v0, a0, g = plan.pos[-1], plan.vel[-1], plan.acc[-1], plan.g
    # x(u) = sum c_k u^k over u = t / T in [0, 1], with x, x', x'' given at both ends.
    c0, c1, c2 = p0, v0 * T, 0.5 * a0 * T * T
    # Solve the end conditions for c3, c4, c5 (position g, velocity 0, acceleration 0).
    e_p = g - (c0 + c1 + c2)
    e_v = -(c1 + 2.0 * c2)
    e_a = -(2.0 * c2)
    c3 = 10.0 * e_p - 4.0 * e_v + 0.5 * e_a
    c4 = -15.0 * e_p + 7.0 * e_v - e_a
    c5 = 6.0 * e_p - 3.0 * e_v + 0.5 * e_a
    u = (np.arange(1, steps + 1) * dt / T)[:, None]
    pos = c0 + c1 * u + c2 * u ** 2 + c3 * u ** 3 + c4 * u ** 4 + c5 * u ** 5
    vel = (c1 + 2 * c2 * u + 3 * c3 * u ** 2 + 4 * c4 * u ** 3 + 5 * c5 * u ** 4) / T
    acc = (2 * c2 + 6 * c3 * u + 12 * c4 * u ** 2 + 20 * c5 * u ** 3) / (T * T)
    t = np.concatenate([plan.t, plan.t[-1] + np.arange(1, steps + 1) * dt])
    pos_all = np.vstack([plan.pos, pos])
    return Plan(t=t, pos=pos_all, vel=np.vstack([plan.vel, vel]),
                acc=np.vstack([plan.acc, acc]), reached=True,
                overshoot=_overshoot(pos_all, t, plan.x0, g, plan.tau),
                x0=plan.x0, g=g, tau=plan.tau)


def learn(demos: Sequence[Union[Demo, Tuple[np.ndarray, np.ndarray]]],
          dims: Sequence[str] = DEFAULT_DIMS, config: Optional[DMPConfig] = None,
          preprocess_kwargs: Optional[dict] = None) -> DMP:
    """Learn one primitive from demonstrations; see DMP.fit."""
    return DMP.fit(demos, dims, config, preprocess_kwargs)


def _prepare_demos(demos: Sequence[Union[Demo, Tuple[np.ndarray, np.ndarray]]],
                   n_dims: int, preprocess_kwargs: dict) -> List[Demo]:
    """Turn the fit() input into uniformly sampled Demo objects with n_dims columns."""
    if isinstance(demos, Demo) or (isinstance(demos, tuple) and len(demos) == 2
                                   and not isinstance(demos[0], (Demo, tuple))):
        demos = [demos]
    try:
        items = list(demos)
    except TypeError:
        raise ValueError('demos must be a list of Demo objects or (t, Y) pairs.') from None
    if not items:
        raise ValueError('demos is empty; at least one demonstration is needed.')
    prepared = []
    for i, item in enumerate(items):
        if not isinstance(item, Demo):
            try:
                t, y = item
            except (TypeError, ValueError):
                raise ValueError(f'demo {i} must be a Demo or a (t, Y) pair, '
                                 f'got {type(item).__name__}.') from None
            demo = preprocess(t, y, **preprocess_kwargs)
            if demo.pos.shape[1] != n_dims:
                raise ValueError(f'demo {i}: Y has {demo.pos.shape[1]} columns but dims '
                                 f'names {n_dims}; they must match (shape (T, {n_dims})).')
        else:
            demo = item
            _check_demo(demo, i, n_dims)
        prepared.append(demo)
    return prepared


def _check_demo(demo: Demo, index: int, n_dims: int) -> None:
    """Raise ValueError unless demo is uniformly sampled with n_dims columns."""
    t = np.asarray(demo.t, dtype=float)
    for name in ('pos', 'vel', 'acc'):
        array = np.asarray(getattr(demo, name))
        if array.ndim != 2 or array.shape != (t.shape[0], n_dims):
            raise ValueError(f'demo {index}: {name} must have shape ({t.shape[0]}, {n_dims})'
                             f' to match t and dims, got {array.shape}.')
        # A sum is NaN or inf when any element is (or for absurd values > 1e300).
        if not math.isfinite(float(np.sum(array))):
            raise ValueError(f'demo {index}: {name} contains NaN or inf.')
    if t.ndim != 1 or t.shape[0] < 3 or not math.isfinite(float(np.sum(t))):
        raise ValueError(f'demo {index}: t must be a finite 1-D array of >= 3 samples.')
    steps = np.diff(t)
    if steps.min() <= 0.0 or steps.max() - steps.min() > 1e-6 * steps.mean() + 1e-12:
        raise ValueError(f'demo {index}: t must be uniformly spaced; '
                         f'run demo.preprocess() on recorded data first.')


def _regression_sums(demo: Demo, config: DMPConfig, centers: np.ndarray,
                     widths: np.ndarray) -> Tuple[float, _KernelBand, np.ndarray]:
    """(tau, kernels, sums) of one demo normalised by its own tau, x0 and g.

    sums (n_dims + 1 x n_basis): the LWR numerators sum_k psi_ik s_k f_target,k of each
    dimension, then the denominators sum_k psi_ik s_k^2.  The samples include
    config.rest_padding of virtual rest samples after the demo, where x = g and
    v = a = 0, so there f_target = (g - x0) s exactly.
    """
    count, n_dims = demo.pos.shape
    dt = float(demo.t[1] - demo.t[0])
    tau = float(demo.t[-1] - demo.t[0])
    pad = int(round(config.rest_padding * (count - 1)))
    kernels = _KernelBand(-config.alpha * dt / tau, count + pad, centers, widths)
    s = kernels.s
    x0, g = demo.pos[0], demo.pos[-1]
    # rows[:n_dims] = s f_target (one row per dimension), rows[n_dims] = s^2.  In the
    # rest padding x = g and v = a = 0: f_target = (g - x0) s there.
    padded, rows = kernels.padded_rows(n_dims + 1)
    # In the demo's own (count x n_dims) layout, then transposed once.
    demo_part = demo.acc * (tau * tau / config.K)
    demo_part += demo.vel * (config.D * tau / config.K)
    demo_part += demo.pos
    demo_part -= g
    target = rows[:n_dims]
    target[:, :count] = demo_part.T
    target *= s
    np.multiply(s, s, out=rows[n_dims])
    target += np.multiply.outer(g - x0, rows[n_dims])
    return tau, kernels, kernels.sums(padded)
