"""robotsim.laws.check_law: the shipped laws and the example keep the contract; broken laws get one line each."""

import numpy as np
import pytest
from robotsim.config import load
from robotsim.laws import Law, Parameter, check_law, edge_sum, find, relative_points

from conftest import ROOT, WORLDS

SHIPPED = ["paper_fig9_rendezvous", "crowd_rendezvous", "future_delay", "future_flocking",
           "paper_fig5_leader_follower", "showcase_figure_eight"]
FIG9 = WORLDS / "paper_fig9_rendezvous.toml"


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_laws_keep_every_rule(name):
    world = load(WORLDS / f"{name}.toml")
    assert check_law(find(world.controller.kind, world.source), world) == []


def test_the_example_keeps_every_rule():
    path = ROOT / "examples" / "finite_time.toml"
    world = load(path)
    law = find(world.controller.kind, world.source)
    assert law.__name__ == "FiniteTime"
    assert check_law(law, path) == []
    assert check_law(law, FIG9) == []  # in a world that names another law: its defaults, its own configure


class Linear(Law):
    """u_i = gain sum_j a_ij (x_j - x_i) on look-ahead points, unbounded (a law that keeps every rule)."""

    def step(self, m, time):
        return self.gain * edge_sum(m, m.weight[:, None] * relative_points(m, self.lookahead)).reshape(m.count, 2)


class Undeclared(Linear):
    """Adds its neighbours' reported speeds without declaring it reads them."""

    def step(self, m, time):
        return super().step(m, time) + 0.0 * edge_sum(m, m.sender_speed)[:, None]


class Declared(Undeclared):
    """The same, declared: it keeps every rule."""

    reports = frozenset({"sender_speed"})


class Absolute(Linear):
    """Pulls every robot towards where the group started (absolute state, read from the world)."""

    def step(self, m, time):
        start = np.asarray(self.context.world.robots.positions, dtype=float)
        if len(start) != m.count:
            return np.zeros((m.count, 2))
        return 0.1 * (start.mean(axis=0) - start)


class Mutates(Linear):
    """Scales its measurements in place."""

    def step(self, m, time):
        m.relative_position[:] *= 2.0
        return super().step(m, time)


class GlobalRandom(Linear):
    """Draws from numpy's global generator."""

    def step(self, m, time):
        return np.random.normal(size=(m.count, 2))


class Memory(Linear):
    """Integrates its commands and forgets nothing on restart."""

    state = ("memory",)

    def __init__(self, context):
        super().__init__(context)
        self.memory = np.zeros((context.count, 2))

    def step(self, m, time):
        self.memory = self.memory + 0.01 * super().step(m, time)
        return self.memory.copy()


class Integers(Linear):
    """Returns integers."""

    def step(self, m, time):
        return np.zeros((m.count, 2), dtype=int)


class FixedCount(Linear):
    """Remembers how many robots there were."""

    def __init__(self, context):
        super().__init__(context)
        self.count = context.count

    def step(self, m, time):
        return np.zeros((self.count, 2))


class Lonely(Linear):
    """Divides by the in-degree, as if every robot had a neighbour."""

    def step(self, m, time):
        with np.errstate(divide="ignore", invalid="ignore"):
            return super().step(m, time) / m.in_degree[:, None]


class NoSuper(Linear):
    """Forgets Law.__init__."""

    def __init__(self, context):
        self.context = context


class Aliases(Linear):
    """Hands back its measurements' own array."""

    def step(self, m, time):
        return m.relative_position[: m.count] if len(m.relative_position) >= m.count else np.zeros((m.count, 2))


class Rows(Linear):
    """Declares a state array but does not resize it itself (nor leave it to the default hooks)."""

    state = ("seen",)

    def __init__(self, context):
        super().__init__(context)
        self.seen = np.zeros(context.count)

    def robot_added(self, position, poses):
        pass


class OutOfBounds(Linear):
    """A law with a bounded parameter (its configure is replaced in the test to break the bound)."""

    parameters = (Parameter("share", float, 0.5, "", "fraction", minimum=0.0, maximum=1.0),)


BROKEN = {
    Absolute: "Absolute: reads absolute state: moving every robot's start in the world changed its commands on the "
              "same relative measurements",
    Mutates: "Mutates: step writes into its measurements (relative_position): copy an array before editing it",
    GlobalRandom: "GlobalRandom: two laws built alike gave different commands on the same measurements: draw random "
                  "numbers from self.context.rng",
    Memory: "Memory: ignores restart: after restart(N) its commands differ from a new law's on the same measurements "
            "(reset its estimates there)",
    Integers: "Integers: step returned dtype int64, not a float array",
    FixedCount: "FixedCount: step returned shape (6, 2), not (N, 2) = (7, 2) (after robot_added, ",
    Lonely: "Lonely: step returned NaN or infinity (6 robots, ",
    NoSuper: "NoSuper: NoSuper.__init__ does not call super().__init__(context) (Law's own set-up: gain, lookahead, "
             "leader, targets are not set)",
    Aliases: "Aliases: step returned an array of its measurements: return a new array",
    Undeclared: "Undeclared: step reads m.sender_speed but does not declare it: add 'sender_speed' to its reports (",
    Rows: "Rows: after robot_added its state 'seen' has 6 rows for 7 robots",
}


@pytest.mark.parametrize("law", list(BROKEN), ids=lambda law: law.__name__)
def test_a_broken_law_gets_the_line_of_the_rule_it_breaks(law):
    lines = check_law(law, FIG9)
    assert any(line.startswith(BROKEN[law]) for line in lines), lines
    assert len(lines) == len(set(lines)) and all("\n" not in line for line in lines)


def test_a_law_that_keeps_the_rules_passes_and_a_value_outside_its_bounds_is_reported(monkeypatch):
    assert check_law(Linear, FIG9) == []
    assert check_law(Declared, FIG9) == []
    assert check_law(OutOfBounds, FIG9) == []
    monkeypatch.setattr(OutOfBounds, "configure", classmethod(lambda _cls, _params, _table, _robots: {"share": 2.0}))
    assert check_law(OutOfBounds, FIG9) == ["OutOfBounds: parameter share = 2.0 is not <= 1"]


def test_not_a_law_and_a_law_without_a_docstring():
    assert check_law(int, FIG9) == ["int: not a subclass of robotsim.laws.Law"]
    undocumented = type("Undocumented", (Linear,), {"__doc__": None})
    assert check_law(undocumented, FIG9) == ["Undocumented: no docstring: `robotsim laws` prints its first line as "
                                             "the law's doc"]
