"""The camera's error and loss models (robotsim.channel) against their declared statistics.

Every statistical check states its bound and has a false-failure probability of about 1e-6 or less (chi-square
and binomial quantiles at 1e-7 each side, or 5 standard errors), over enough samples that a model off by the
amounts named in each test fails it."""

import math

import numpy as np
import pytest
from robotsim.channel import CameraChannel, GilbertElliott, latencies, outliers, range_bearing_noise, transitions
from robotsim.config import load, loads
from robotsim.errors import ConfigError
from robotsim.simulation import Simulation
from scipy import stats

from conftest import world_text

TAIL = 1e-7  # each side's false-failure probability of a quantile bound


def chi_square_ok(residual: np.ndarray, sigma: float) -> bool:
    """Whether sum(residual^2) / sigma^2 lies within the chi-square(n) quantiles at TAIL and 1 - TAIL: the
    sample std agrees with sigma (zero-mean residuals)."""
    n = len(residual)
    statistic = float(np.sum(residual * residual)) / sigma ** 2
    return bool(stats.chi2.ppf(TAIL, n) <= statistic <= stats.chi2.ppf(1 - TAIL, n))


def binomial_ok(hits: int, trials: int, p: float) -> bool:
    low, high = stats.binom.ppf(TAIL, trials, p), stats.binom.ppf(1 - TAIL, trials, p)
    return bool(low <= hits <= high)


def ring(count: int, distance: float, rng: np.random.Generator) -> np.ndarray:
    """`count` true relative positions at `distance` m in random directions."""
    angle = rng.uniform(-math.pi, math.pi, count)
    return distance * np.column_stack((np.cos(angle), np.sin(angle)))


# --- range and bearing noise ------------------------------------------------------------------------------

SIGMA0, PER_M, BEARING = 0.01, 0.02, math.radians(2.0)
SAMPLES = 40_000  # per distance: the std is then known to +-1.8 % (5 standard errors of sqrt(1 / (2n)))


@pytest.mark.parametrize("distance", [0.5, 2.0, 6.0])
def test_range_and_bearing_errors_have_the_declared_standard_deviations(distance):
    rng = np.random.default_rng(11)
    true = ring(SAMPLES, distance, np.random.default_rng(3))
    measured = range_bearing_noise(true, rng, np.full(SAMPLES, SIGMA0), np.full(SAMPLES, PER_M),
                                   np.full(SAMPLES, BEARING))
    range_error = np.hypot(measured[:, 0], measured[:, 1]) - distance
    bearing_error = np.angle(np.exp(1j * (np.arctan2(measured[:, 1], measured[:, 0])
                                          - np.arctan2(true[:, 1], true[:, 0]))))
    sigma_r = SIGMA0 + PER_M * distance
    assert chi_square_ok(range_error, sigma_r), (distance, range_error.std(), sigma_r)
    assert chi_square_ok(bearing_error, BEARING), (distance, bearing_error.std(), BEARING)
    # unbiased: means within 5 standard errors of zero
    assert abs(range_error.mean()) < 5 * sigma_r / math.sqrt(SAMPLES)
    assert abs(bearing_error.mean()) < 5 * BEARING / math.sqrt(SAMPLES)
    # a model without the growth with distance (sigma0 alone) is refused at every distance tested here
    assert not chi_square_ok(range_error, SIGMA0)


def test_range_error_lies_along_the_line_of_sight_and_bearing_error_across_it():
    rng = np.random.default_rng(5)
    true = ring(2000, 3.0, np.random.default_rng(6))
    ones = np.ones(len(true))
    radial = range_bearing_noise(true, rng, 0.05 * ones, 0.0 * ones, 0.0 * ones)
    direction = true / 3.0
    across = radial[:, 0] * direction[:, 1] - radial[:, 1] * direction[:, 0]
    np.testing.assert_allclose(across, 0.0, atol=1e-12)  # no error across the line of sight
    assert np.abs(np.hypot(radial[:, 0], radial[:, 1]) - 3.0).max() > 0.05
    turned = range_bearing_noise(true, rng, 0.0 * ones, 0.0 * ones, 0.1 * ones)
    np.testing.assert_allclose(np.hypot(turned[:, 0], turned[:, 1]), 3.0)  # the range untouched


def test_noise_free_parameters_return_the_truth_and_the_same_seed_the_same_bits():
    true = ring(500, 2.0, np.random.default_rng(1))
    zeros = np.zeros(len(true))
    np.testing.assert_allclose(range_bearing_noise(true, np.random.default_rng(0), zeros, zeros, zeros), true,
                               atol=1e-12)
    ones = np.ones(len(true))
    a = range_bearing_noise(true, np.random.default_rng(9), 0.01 * ones, 0.02 * ones, 0.03 * ones)
    b = range_bearing_noise(true, np.random.default_rng(9), 0.01 * ones, 0.02 * ones, 0.03 * ones)
    c = range_bearing_noise(true, np.random.default_rng(10), 0.01 * ones, 0.02 * ones, 0.03 * ones)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


def test_range_reading_is_never_negative():
    true = np.tile([[0.01, 0.0]], (5000, 1))
    ones = np.ones(len(true))
    measured = range_bearing_noise(true, np.random.default_rng(2), 0.5 * ones, 0.0 * ones, 0.0 * ones)
    assert (measured[:, 0] >= 0).all() and (measured[:, 0] == 0).sum() > 1000  # clipped at zero, not folded


# --- outliers ---------------------------------------------------------------------------------------------

def test_outlier_rate_matches_within_a_binomial_bound_and_wild_readings_fill_the_cone():
    count, rate, reach, half = 200_000, 0.01, 4.0, math.radians(60)
    true = np.tile([[-1.0, 0.25]], (count, 1))  # behind the robot: a wild reading cannot land there
    out = outliers(true, np.random.default_rng(4), np.full(count, rate), np.full(count, reach), np.full(count, half))
    wild = (out != true).any(axis=1)
    assert binomial_ok(int(wild.sum()), count, rate), wild.sum()
    assert not binomial_ok(int(wild.sum()), count, 1.5 * rate)  # a rate off by half would be noticed
    np.testing.assert_array_equal(true, np.tile([[-1.0, 0.25]], (count, 1)))  # the input is not written
    w = out[wild]
    distance = np.hypot(w[:, 0], w[:, 1])
    bearing = np.arctan2(w[:, 1], w[:, 0])
    assert distance.max() <= reach and np.abs(bearing).max() <= half + 1e-12
    # uniform over the cone's area: (d / R)^2 and the bearing are uniform (Kolmogorov-Smirnov, p > 1e-6)
    assert stats.kstest((distance / reach) ** 2, "uniform").pvalue > 1e-6
    assert stats.kstest((bearing + half) / (2 * half), "uniform").pvalue > 1e-6
    assert stats.kstest(distance / reach, "uniform").pvalue < 1e-6  # not uniform in range: the area is


def test_outliers_per_edge_rates_and_an_infinite_range_is_refused():
    count = 100_000
    rate = np.where(np.arange(count) % 2 == 0, 0.0, 0.05)
    true = np.tile([[1.0, 0.0]], (count, 1))
    out = outliers(true, np.random.default_rng(8), rate, np.full(count, 2.0), np.full(count, math.pi))
    wild = (out != true).any(axis=1)
    assert not wild[::2].any()
    assert binomial_ok(int(wild[1::2].sum()), count // 2, 0.05)
    with pytest.raises(ValueError, match="finite camera range"):
        outliers(true, np.random.default_rng(8), rate, np.full(count, math.inf), np.full(count, math.pi))


# --- Gilbert-Elliott loss ---------------------------------------------------------------------------------

def run_channel(loss: float, burst: float, pairs: int = 1000, steps: int = 2000, seed: int = 7) -> np.ndarray:
    """(steps, pairs) bool: which of `pairs` receiver-sender readings were lost at each step."""
    n = int(math.isqrt(pairs)) + 2
    receiver, sender = np.divmod(np.arange(pairs), n)
    channel = GilbertElliott(np.full(n, loss), np.full(n, burst))
    rng = np.random.default_rng(seed)
    return np.array([channel.lost(receiver, sender, rng, step=t) for t in range(steps)])


def runs(lost: np.ndarray, value: bool) -> np.ndarray:
    """Lengths of the complete runs of `value` along axis 0 of `lost` (steps, pairs): runs cut by the start or
    the end are left out."""
    lengths = []
    for column in lost.T:
        change = np.flatnonzero(np.diff(column.astype(np.int8))) + 1
        bounds = np.concatenate(([0], change, [len(column)]))
        starts, stops = bounds[:-1], bounds[1:]
        inner = (starts > 0) & (stops < len(column)) & (column[starts] == value)
        lengths.append(stops[inner] - starts[inner])
    return np.concatenate(lengths)


def test_transition_probabilities_from_loss_and_burst():
    p, r = transitions(np.array([0.1, 0.1, 0.5]), np.array([5.0, 0.0, 2.0]))
    np.testing.assert_allclose(r, [0.2, 0.9, 0.5])
    np.testing.assert_allclose(p, [0.2 * 0.1 / 0.9, 0.1, 0.5])
    np.testing.assert_allclose(p / (p + r), [0.1, 0.1, 0.5])  # the stationary loss is the declared one
    with pytest.raises(ValueError, match="burst"):
        transitions(np.array([0.9]), np.array([2.0]))  # bursts of 2 cannot make 90 % loss (needs >= 9)


def test_bursts_follow_the_gilbert_elliott_parameters():
    loss, burst = 0.1, 5.0
    lost = run_channel(loss, burst)
    p, r = transitions(np.array([loss]), np.array([burst]))
    lam = 1 - p[0] - r[0]
    # mean loss rate: the Markov chain's standard error sqrt(pi (1 - pi) (1 + lam) / ((1 - lam) T)) per pair,
    # over independent pairs
    samples = lost.size
    se_rate = math.sqrt(loss * (1 - loss) * (1 + lam) / (1 - lam) / samples)
    assert abs(lost.mean() - loss) < 5 * se_rate, (lost.mean(), se_rate)
    # burst lengths are geometric with mean 1 / r = burst: mean within 5 standard errors sqrt(1 - r) / r / sqrt(n)
    bursts = runs(lost, True)
    se_burst = math.sqrt(1 - r[0]) / r[0] / math.sqrt(len(bursts))
    assert abs(bursts.mean() - burst) < 5 * se_burst, (bursts.mean(), se_burst, len(bursts))
    assert binomial_ok(int((bursts == 1).sum()), len(bursts), r[0])  # P(L = 1) = r
    # the transitions themselves: of the steps in the good state, a fraction p is followed by a loss, and of
    # those in the bad state a fraction r by a reading (binomial given the visits, by the Markov property).
    # (Complete good runs are not averaged: with a mean of 1 / p = 45 steps in 2000-step windows, leaving out
    # the runs cut by the window's ends biases their mean down by about var / T = 1 step.)
    before, after = lost[:-1], lost[1:]
    assert binomial_ok(int((~before & after).sum()), int((~before).sum()), p[0])
    assert binomial_ok(int((before & ~after).sum()), int(before.sum()), r[0])
    assert not binomial_ok(int((~before & after).sum()), int((~before).sum()), 1.2 * p[0])


def test_bursty_and_independent_loss_share_the_rate_but_not_the_bursts():
    loss = 0.1
    bursty, independent = run_channel(loss, 5.0), run_channel(loss, 0.0, seed=8)
    for lost, burst in ((bursty, 5.0), (independent, 1 / (1 - loss))):
        p, r = transitions(np.array([loss]), np.array([burst]))
        lam = 1 - p[0] - r[0]
        se = math.sqrt(loss * (1 - loss) * (1 + lam) / (1 - (lam if lam < 1 else 0.0)) / lost.size)
        assert abs(lost.mean() - loss) < 5 * se
    mean_independent = runs(independent, True).mean()
    assert abs(mean_independent - 1 / (1 - loss)) < 0.01  # 1.111 steps: lone losses
    assert runs(bursty, True).mean() > 4 * mean_independent
    # lag-1 autocorrelation of the loss indicator: lambda = 1 - p - r (0.778 bursty, 0 independent)
    def lag1(lost):
        x = lost.astype(float) - lost.mean()
        return float((x[1:] * x[:-1]).mean() / (x * x).mean())
    assert abs(lag1(independent)) < 0.005
    assert abs(lag1(bursty) - (1 - 0.2 - 0.2 / 9)) < 0.01


def test_independent_loss_is_the_dropout_draw_exactly():
    receiver = np.repeat(np.arange(30), 29)
    sender = np.array([s for r in range(30) for s in range(30) if s != r])
    channel = GilbertElliott(np.full(30, 0.2), np.zeros(30))
    mine, plain = np.random.default_rng(12), np.random.default_rng(12)
    for t in range(50):
        np.testing.assert_array_equal(channel.lost(receiver, sender, mine, step=t),
                                      plain.random(len(receiver)) < 0.2)


def test_first_sighting_is_stationary_and_a_return_after_k_steps_uses_the_k_step_transition():
    loss, burst, pairs, k = 0.1, 5.0, 200_000, 3
    n = 500
    receiver, sender = np.divmod(np.arange(pairs), n)
    channel = GilbertElliott(np.full(n, loss), np.full(n, burst))
    rng = np.random.default_rng(13)
    first = channel.lost(receiver, sender, rng, step=0)
    assert binomial_ok(int(first.sum()), pairs, loss)
    again = channel.lost(receiver, sender, rng, step=k)  # unseen for k steps
    p, r = transitions(np.array([loss]), np.array([burst]))
    fade = (1 - p[0] - r[0]) ** k
    bad_bad, good_bad = loss + (1 - loss) * fade, loss * (1 - fade)
    assert binomial_ok(int(again[first].sum()), int(first.sum()), bad_bad)
    assert binomial_ok(int(again[~first].sum()), int((~first).sum()), good_bad)
    one_step_bad_bad = 1 - r[0]  # what a chain that ignored the gap would give
    assert not binomial_ok(int(again[first].sum()), int(first.sum()), one_step_bad_bad)
    # a second reading within the same step reads the same states
    np.testing.assert_array_equal(channel.lost(receiver, sender, rng, step=k), again)


def test_pair_memory_dense_sparse_and_pruned_give_the_same_draws():
    class Sparse(GilbertElliott):
        DENSE_LIMIT = 0  # the sorted table, as for N^2 over the limit

    class Unpruned(Sparse):
        PRUNE_EVERY = 10 ** 9

    n = 100
    loss, burst = np.full(n, 0.1), np.full(n, 3.0)
    dense, sparse, unpruned = GilbertElliott(loss, burst), Sparse(loss, burst), Unpruned(loss, burst)
    streams = [np.random.default_rng(14) for _ in range(3)]
    pick = np.random.default_rng(15)
    for t in range(400):
        receiver = np.arange(n)
        sender = (receiver + 1 + (t // 50)) % n  # the neighbour changes every 50 steps
        extra = np.unique(pick.integers(0, n * n, size=30))  # and a few pairs come and go
        keys = np.union1d(receiver * n + sender, extra[extra // n != extra % n])
        r, s = np.divmod(keys, n)
        step = t + (t // 100) * 7  # with gaps of k steps
        channels = (dense, sparse, unpruned)
        draws = [channel.lost(r, s, rng, step=step) for channel, rng in zip(channels, streams, strict=True)]
        np.testing.assert_array_equal(draws[0], draws[1])
        np.testing.assert_array_equal(draws[0], draws[2])
    assert sparse.pairs < unpruned.pairs  # the pairs not seen for long are forgotten, with the same draws
    assert dense.pairs == unpruned.pairs


def test_robots_changed_resets_the_pairs_and_resizes_the_parameters():
    channel = GilbertElliott(np.array([0.1, 0.2, 0.3]), np.array([2.0, 3.0, 4.0]))
    channel.lost(np.array([0, 1]), np.array([1, 2]), np.random.default_rng(0), step=0)
    assert channel.pairs == 2
    channel.robots_changed(4)
    assert channel.pairs == 0 and channel.count == 4
    np.testing.assert_allclose(channel.loss, [0.1, 0.2, 0.3, 0.3])
    channel.robots_changed(2, loss=np.array([0.0, 0.5]), burst=np.array([0.0, 2.0]))
    np.testing.assert_allclose(channel.burst, [0.0, 2.0])
    lost = channel.lost(np.zeros(1000, dtype=int), np.ones(1000, dtype=int), np.random.default_rng(1), step=1)
    assert not lost.any()  # receiver 0 now declares no loss


def test_same_seed_same_loss_bits():
    a, b = run_channel(0.2, 4.0, pairs=100, steps=200, seed=3), run_channel(0.2, 4.0, pairs=100, steps=200, seed=3)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != run_channel(0.2, 4.0, pairs=100, steps=200, seed=4).tobytes()


# --- per-robot latency ------------------------------------------------------------------------------------

def test_latencies_are_uniform_within_their_range_and_follow_the_seed():
    count = 20_000
    low, high = np.full(count, 0.02), np.full(count, 0.08)
    drawn = latencies(low, high, seed=5)
    assert drawn.min() >= 0.02 and drawn.max() <= 0.08
    assert stats.kstest((drawn - 0.02) / 0.06, "uniform").pvalue > 1e-6
    assert latencies(low, high, seed=5).tobytes() == drawn.tobytes()
    assert latencies(low, high, seed=6).tobytes() != drawn.tobytes()
    fixed = latencies(np.array([0.05, 0.02, 0.0]), np.array([0.05, 0.08, 0.0]), seed=5)
    assert fixed[0] == 0.05 and fixed[2] == 0.0
    assert fixed[1] == drawn[1]  # robot 1's draw depends on the seed and its own range only
    with pytest.raises(ValueError, match="min <= max"):
        latencies(np.array([0.1]), np.array([0.05]), seed=0)


LATENCY_ROBOTS = ("\n[[robots]]\ncount = 40\n"
                  "placement = { kind = \"random\", region = [2.0, 2.0, 12.0, 12.0] }\n"
                  "heading = \"random\"\ndelay = {delay}\n"
                  "[[robots]]\nposition = [0.5, 0.5]\n")


def latency_world(delay: str, seed: int = 3):
    text = world_text(robots=LATENCY_ROBOTS.replace("{delay}", delay), arena="width = 12.0\nheight = 12.0",
                      sensing="delay = 0.01").replace("seed = 3", f"seed = {seed}")
    return loads(text, source="w.toml")


def test_a_group_latency_range_draws_each_robots_own_and_leaves_placement_alone():
    drawn, fixed = latency_world("[0.02, 0.08]"), latency_world("0.05")
    delays = drawn.robots.delay
    assert delays[:40].min() >= 0.02 and delays[:40].max() <= 0.08 and len(set(delays[:40].tolist())) == 40
    assert delays[40] == 0.01  # the other group keeps [sensing] delay
    np.testing.assert_array_equal(drawn.robots.positions, fixed.robots.positions)  # the placement stream
    np.testing.assert_array_equal(drawn.robots.headings, fixed.robots.headings)
    # the control loop rounds each robot's latency to whole control steps (0.01 s): 2 to 8 steps
    steps = set(drawn.robot_delay_steps[:40].tolist())
    assert steps <= set(range(2, 9)) and len(steps) >= 5
    assert latency_world("[0.02, 0.08]").robots.delay.tobytes() == delays.tobytes()  # same seed, same bits
    assert latency_world("[0.02, 0.08]", seed=4).robots.delay.tobytes() != delays.tobytes()
    assert latency_world("[0.05, 0.05]").robots.delay.tolist() == fixed.robots.delay.tolist()


@pytest.mark.parametrize("value, expected", [
    ("[0.08, 0.02]", "robots[0].delay: [min, max] must have 0 <= min <= max <= 1000 (s), got [0.08, 0.02]"),
    ("[-0.1, 0.02]", "robots[0].delay: [min, max] must have 0 <= min <= max <= 1000 (s), got [-0.1, 0.02]"),
    ("[0.1]", "robots[0].delay: must be a list of 2 numbers, got"),
])
def test_a_latency_range_is_checked_like_every_key(value, expected):
    with pytest.raises(ConfigError) as info:
        latency_world(value)
    assert str(info.value).startswith(f"w.toml: {expected}")
    assert "\n" not in str(info.value)


# --- the sensor's channel ---------------------------------------------------------------------------------

def camera_channel(n: int, rng: np.random.Generator, **given) -> CameraChannel:
    arrays = {"noise": 0.0, "loss": 0.0, "burst": 0.0, "range_noise": 0.0, "range_noise_per_m": 0.0,
              "bearing_noise": 0.0, "outliers": 0.0, "camera_range": 4.0, "fov": 2 * math.pi, **given}
    return CameraChannel(rng, **{key: np.broadcast_to(np.asarray(value, dtype=float), (n,))
                                 for key, value in arrays.items()})


def sensing_rng(seed: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed).spawn(1)[0]))


def test_independent_camera_loss_is_the_old_dropout_stream_and_bursts_draw_from_it_too():
    receiver, sender = np.divmod(np.arange(90), 10)
    keep = receiver != sender
    receiver, sender = receiver[keep], sender[keep]
    dropout = np.random.Generator(np.random.PCG64(np.random.SeedSequence(4).spawn(1)[0].spawn(1)[0]))
    plain = camera_channel(10, sensing_rng(4), loss=0.3)
    for t in range(20):
        np.testing.assert_array_equal(plain.lost(receiver, sender, t), dropout.random(len(receiver)) < 0.3)
    assert camera_channel(10, sensing_rng(4)).lost(receiver, sender, 0) is None  # nothing lost, nothing drawn
    # per-receiver loss: receivers 0-4 lose nothing, 5-9 half
    mixed = camera_channel(10, sensing_rng(4), loss=np.where(np.arange(10) < 5, 0.0, 0.5))
    lost = np.array([mixed.lost(receiver, sender, t) for t in range(400)])
    assert not lost[:, receiver < 5].any()
    assert binomial_ok(int(lost[:, receiver >= 5].sum()), int((receiver >= 5).sum()) * 400, 0.5)
    bursty = camera_channel(10, sensing_rng(4), loss=0.3, burst=4.0)
    lost = np.array([bursty.lost(receiver, sender, t) for t in range(2000)])
    assert abs(runs(lost, True).mean() - 4.0) < 0.25 and abs(lost.mean() - 0.3) < 0.03


def test_camera_errors_use_their_own_streams_and_follow_the_receivers_parameters():
    n = 4
    receiver = np.repeat(np.arange(n), 5000)
    true = ring(len(receiver), 2.0, np.random.default_rng(0))
    channel = camera_channel(n, sensing_rng(6), range_noise=np.array([0.0, 0.05, 0.0, 0.0]),
                             bearing_noise=np.array([0.0, 0.0, 0.02, 0.0]), outliers=np.array([0.0, 0.0, 0.0, 0.1]),
                             fov=math.radians(90))
    read = channel.readings(receiver, true)
    error = np.hypot(read[:, 0], read[:, 1]) - 2.0
    assert np.abs(read[receiver == 0] - true[receiver == 0]).max() < 1e-12
    assert chi_square_ok(error[receiver == 1], 0.05)
    assert np.abs(error[receiver == 2]).max() < 1e-12  # bearing only: the range is kept
    wild = (np.abs(read - true) > 1e-12).any(axis=1) & (receiver == 3)
    assert binomial_ok(int(wild.sum()), 5000, 0.1)
    again = camera_channel(n, sensing_rng(6), range_noise=np.array([0.0, 0.05, 0.0, 0.0]),
                           bearing_noise=np.array([0.0, 0.0, 0.02, 0.0]), outliers=np.array([0.0, 0.0, 0.0, 0.1]),
                           fov=math.radians(90))
    assert again.readings(receiver, true).tobytes() == read.tobytes()  # same seed, same bits
    plain = camera_channel(n, sensing_rng(6))
    assert plain.readings(receiver, true) is true  # nothing declared: untouched, nothing drawn


def test_cartesian_noise_is_the_sensing_streams_draw_and_per_receiver_when_cameras_differ():
    receiver = np.repeat(np.arange(3), 20_000)
    true = ring(len(receiver), 1.0, np.random.default_rng(0))
    one = camera_channel(3, sensing_rng(2), noise=0.03).readings(receiver, true)
    np.testing.assert_array_equal(one, true + sensing_rng(2).normal(0.0, 0.03, size=true.shape))  # [sensing] noise
    each = camera_channel(3, sensing_rng(2), noise=np.array([0.0, 0.01, 0.05])).readings(receiver, true)
    error = (each - true).ravel()
    by = np.repeat(receiver, 2)
    assert not error[by == 0].any()
    assert chi_square_ok(error[by == 1], 0.01) and chi_square_ok(error[by == 2], 0.05)


def test_camera_channel_follows_the_robot_table():
    channel = camera_channel(3, sensing_rng(1), loss=np.array([0.1, 0.2, 0.3]), burst=3.0)
    channel.lost(np.array([0, 1]), np.array([1, 2]), 0)
    channel.robots_changed(5)
    np.testing.assert_allclose(channel.loss, [0.1, 0.2, 0.3, 0.3, 0.3])
    assert channel.count == 5 and channel.bursty
    channel.robots_changed(2)
    np.testing.assert_allclose(channel.loss, [0.1, 0.2])


# --- end to end: a world file's camera ----------------------------------------------------------------------

CAMERA_WORLD = """
name = "bursty camera"
seed = 21

[sim]
dt = 0.01
control_dt = 0.01
duration = 30.0

[arena]
width = 8.0
height = 8.0

[graph]
kind = "complete"

[controller]
kind = "rendezvous"
gain = 0.3

[[robots]]
count = 6
placement = { kind = "circle", center = [4.0, 4.0], radius = 2.0 }
heading = "inward"

[robots.camera]
range = 6.0
"""


def camera_world(tmp_path, camera: str):
    path = tmp_path / "camera.toml"
    path.write_text(CAMERA_WORLD + camera)
    return load(path)


def measured_runs(world, steps: int) -> np.ndarray:
    """(steps, N (N - 1)) bool: which directed pairs the cameras did NOT measure at each step (StateView.sight)."""
    sim = Simulation(world)
    n = world.robots.count
    lost = np.ones((steps, n * n), dtype=bool)
    for t in range(steps):
        sim.step()
        sight = sim.view.sight
        lost[t, sight.receiver * n + sight.sender] = False
    return lost[:, (np.arange(n * n) // n) != (np.arange(n * n) % n)]


def test_a_world_files_bursty_camera_loses_readings_in_the_declared_bursts(tmp_path):
    loss, burst, steps = 0.2, 6.0, 1500
    bursty = measured_runs(camera_world(tmp_path, f"loss = {loss}\nburst = {burst}\n"), steps)
    independent = measured_runs(camera_world(tmp_path, f"loss = {loss}\n"), steps)
    for lost, mean_burst in ((bursty, burst), (independent, 1 / (1 - loss))):
        p, r = transitions(np.array([loss]), np.array([0.0 if lost is independent else burst]))
        lam = 1 - p[0] - r[0]
        se_rate = math.sqrt(loss * (1 - loss) * (1 + lam) / (1 - lam) / lost.size)
        assert abs(lost.mean() - loss) < 5 * se_rate, (lost.mean(), se_rate)
        bursts = runs(lost, True)
        se_burst = math.sqrt(1 - r[0]) / r[0] / math.sqrt(len(bursts))
        assert abs(bursts.mean() - mean_burst) < 5 * se_burst, (bursts.mean(), mean_burst, se_burst)
        before, after = lost[:-1], lost[1:]
        assert binomial_ok(int((~before & after).sum()), int((~before).sum()), p[0])
        assert binomial_ok(int((before & ~after).sum()), int(before.sum()), r[0])
    assert runs(bursty, True).mean() > 3 * runs(independent, True).mean()


def test_a_world_files_camera_errors_match_its_declared_standard_deviations(tmp_path):
    world = camera_world(tmp_path, "range_noise = 0.02\nrange_noise_per_m = 0.03\nbearing_noise = 3.0\n")
    sim = Simulation(world)
    poses = sim.poses
    range_errors, bearing_errors, sigmas = [], [], []
    for _ in range(600):
        m = sim.measure()  # the same state, read again: fresh errors each time
        offset = poses[m.sender, :2] - poses[m.receiver, :2]
        heading = poses[m.receiver, 2]
        true_bearing = np.arctan2(offset[:, 1], offset[:, 0]) - heading
        distance = np.hypot(offset[:, 0], offset[:, 1])
        read = m.relative_position
        range_errors.append(np.hypot(read[:, 0], read[:, 1]) - distance)
        bearing_errors.append(np.angle(np.exp(1j * (np.arctan2(read[:, 1], read[:, 0]) - true_bearing))))
        sigmas.append(0.02 + 0.03 * distance)
    range_error, sigma = np.concatenate(range_errors), np.concatenate(sigmas)
    assert chi_square_ok(range_error / sigma, 1.0)  # standardised by each reading's own sigma_r(d)
    assert chi_square_ok(np.concatenate(bearing_errors), math.radians(3.0))
    assert not chi_square_ok(range_error / 0.02, 1.0)  # without the growth with distance it would not pass


def test_live_edits_keep_each_robots_camera_channel(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(CAMERA_WORLD.replace("count = 6", "count = 3").replace("radius = 2.0 }", "radius = 1.0 }")
                    + "loss = 0.5\nburst = 3.0\n"
                    + "\n[[robots]]\ncount = 3\nplacement = { kind = \"circle\", center = [4.0, 4.0], radius = 2.5 }\n")
    sim = Simulation(load(path))
    sim.remove_robot(0)  # of the lossy group: the lossless group's robots move down to 2, 3, 4
    sim.add_robot([4.0, 6.4])  # beside a lossless robot (robot 4 of the outer circle): lossless
    sim.add_robot([4.0, 4.9])  # beside a lossy one: lossy
    lossless, lossy = [2, 3, 4, 5], [0, 1, 6]
    seen = np.zeros(sim.count, dtype=int)
    for _ in range(200):
        sim.step()
        np.add.at(seen, sim.view.sight.receiver, 1)
    edges = 200 * np.bincount(sim.topology.receiver, minlength=sim.count)  # the graph's in-edges (all in view)
    assert (seen[lossless] == edges[lossless]).all(), (seen, edges)
    assert (seen[lossy] < 0.8 * edges[lossy]).all(), (seen, edges)


def test_a_camera_worlds_channel_gives_the_same_bits_for_the_same_seed(tmp_path):
    camera = "loss = 0.2\nburst = 4.0\nrange_noise = 0.01\nbearing_noise = 1.0\noutliers = 0.02\n"
    first, second = (measured_runs(camera_world(tmp_path, camera), 150) for _ in range(2))
    assert first.tobytes() == second.tobytes()
    other = tmp_path / "other.toml"
    other.write_text((CAMERA_WORLD + camera).replace("seed = 21", "seed = 22"))
    assert measured_runs(load(other), 150).tobytes() != first.tobytes()
    poses = []
    for _ in range(2):
        sim = Simulation(camera_world(tmp_path, camera))
        for _ in range(150):
            sim.step()
        poses.append(sim.poses.tobytes())
    assert poses[0] == poses[1]
