"""The law contract from a user's side: a law defined here, outside the package, through every front end;
MODULE:NAME and entry points; `robotsim laws`; bad plugins as one line, exit 2, nothing written."""

import json
import os
import subprocess
import sys
from importlib.metadata import EntryPoint

import numpy as np
import pytest

from robotsim.cli import main
from robotsim.config import ConfigError, load, loads
from robotsim.laws import HEADINGS, Law, Parameter, available, edge_sum, register, relative_points
from robotsim.laws import registry
from robotsim.simulation import Simulation

from conftest import ROOT, world_text


class HalfSpeed(Law):
    """Rendezvous at a fraction of the speed: u_i = share * gain sum_j a_ij z_ij (a law defined in a test)."""

    name = "test_half_speed"
    parameters = (Parameter("share", float, 0.5, "", "fraction of the linear law's command", minimum=0.0,
                            strict_min=True, maximum=1.0),)
    state = ("steps_seen",)

    def __init__(self, context):
        super().__init__(context)
        self.share = context.params["share"]
        self.steps_seen = np.zeros(context.count)  # per-robot state: resized by live edits

    def step(self, m, time):
        self.steps_seen = self.steps_seen + 1 if len(self.steps_seen) == m.count else np.ones(m.count)
        z = relative_points(m, self.lookahead)
        u = self.share * self.gain * edge_sum(m, m.weight[:, None] * z).reshape(m.count, 2)
        norm = np.maximum(np.hypot(u[:, 0], u[:, 1]) / m.max_speed, 1.0)
        return u / norm[:, None]


register(HalfSpeed)

SMALL = dict(robot="radius = 0.02\nmax_speed = 1.0\nmax_turn_rate = 20.0", safety="enabled = false",
             sim="dt = 0.01\nduration = 3.0", render="width = 320\nheight = 192\nfps = 10")


def write_world(tmp_path, controller, name="w.toml", **tables):
    path = tmp_path / name
    path.write_text(world_text(controller=controller, **{**SMALL, **tables}))
    return path


def test_a_law_from_a_test_file_runs_through_run_analyze_plot_and_sandbox(tmp_path, capsys):
    world = write_world(tmp_path, 'kind = "test_half_speed"\ngain = 0.2\nshare = 0.5\nlookahead = 0.05')
    video, summary, log, figure = (tmp_path / n for n in ("w.mp4", "w.json", "w.npz", "w.png"))
    assert main(["run", str(world), "-o", str(video), "--summary", str(summary), "--log", str(log), "-q"]) == 0
    data = json.loads(summary.read_text())
    assert data["law"] == "test_half_speed" and data["quantity"] == "look-ahead point"
    assert video.stat().st_size > 1000
    # the law's own parameter reached its step: half the gain meets more slowly than the full one
    full = Simulation(loads(world.read_text().replace("share = 0.5", "share = 1.0"), source=str(world)))
    half = Simulation(loads(world.read_text(), source=str(world)))
    for sim in (full, half):
        sim.run(1.0)
    assert half.disagreement() > 1.2 * full.disagreement()
    assert main(["analyze", str(world), "--json"]) == 0
    analyzed = json.loads(capsys.readouterr().out)
    assert analyzed["law"] == "test_half_speed" and analyzed["consensus_quantity"] == "look-ahead point (m)"
    assert main(["plot", str(log), "-o", str(figure), "-q"]) == 0
    assert figure.stat().st_size > 10000

    from robotsim.sandbox import Sandbox

    box = Sandbox(loads(world.read_text(), source=str(world)), size=(320, 240), output_dir=tmp_path)
    try:
        box.run(3)
        box.sim.live.add_robot((1.5, 1.5))
        assert box.sim.law.steps_seen.shape == (4,)  # declared state resized, its name unknown to robotsim
        box.sim.live.remove_robot(0)
        assert box.sim.law.steps_seen.shape == (3,)
        box.run(2)
    finally:
        box.close()


def test_laws_lists_every_law_with_parameters_defaults_units(capsys):
    assert main(["laws", "-q"]) == 0
    out = capsys.readouterr().out
    for name in ("rendezvous", "leader_follower", "flocking", "test_half_speed"):
        assert f"\n{name}: " in "\n" + out
    assert "speed (float [>= 0]) = 0.2 m/s: cruise speed of every robot" in out
    assert "share (float [> 0, <= 1]) = 0.5: fraction of the linear law's command" in out
    assert "mode (str [heading | formation]) = 'heading'" in out


def test_parameters_are_validated_like_every_key():
    def error(controller):
        with pytest.raises(ConfigError) as info:
            loads(world_text(controller=controller), source="x.toml")
        return str(info.value)

    assert error('kind = "test_half_speed"\nshare = 2.0') == "x.toml: controller.share: must be <= 1, got 2"
    assert error('kind = "test_half_speed"\nshar = 0.3') == "x.toml: controller.shar: unknown key; did you mean 'share'?"
    assert error('kind = "flocking"\nmode = "heading"').startswith("x.toml: controller.mode: unknown key")
    assert "did you mean 'flocking'" in error('kind = "flockin"')
    world = loads(world_text(controller='kind = "test_half_speed"'), source="x.toml")
    assert world.controller.params == {"share": 0.5} and world.controller["share"] == 0.5


def test_register_as_decorator_and_entry_points(monkeypatch, tmp_path):
    @register(name="test_still")
    class Still(Law):
        """Nobody moves."""

        def step(self, m, time):
            return np.zeros((m.count, 2))

    assert available()["test_still"] is Still
    module = tmp_path / "robotsim_test_plugin.py"
    module.write_text("from robotsim.laws import Law, HEADINGS\nimport numpy as np\n\n"
                      "class Spin(Law):\n    '''Everyone turns in place.'''\n    quantity = HEADINGS\n"
                      "    def step(self, m, time):\n        u = np.zeros((m.count, 2))\n"
                      "        u[:, 1] = 0.1\n        return u\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    points = {"test_spin": EntryPoint(name="test_spin", value="robotsim_test_plugin:Spin", group=registry.ENTRY_POINT_GROUP),
              "test_broken": EntryPoint(name="test_broken", value="robotsim_no_such_module:X",
                                        group=registry.ENTRY_POINT_GROUP)}
    monkeypatch.setattr(registry, "_entry_points", lambda: points)
    sim = Simulation(loads(world_text(controller='kind = "test_spin"', safety="enabled = false"), source="e.toml"))
    sim.run(0.5)
    assert sim.law.quantity is HEADINGS and np.all(sim.poses[:, 2] != 0)
    assert "test_spin" in available() and "test_broken" not in available()
    with pytest.raises(ConfigError, match=r"^e.toml: controller.kind: law 'test_broken' \(entry point robotsim.laws\): "
                                          r"loading failed: ModuleNotFoundError"):
        loads(world_text(controller='kind = "test_broken"'), source="e.toml")


BAD = {
    "no module": ('kind = "no_such_module_here:Law"',
                  "controller.kind: law 'no_such_module_here:Law': no module 'no_such_module_here' (looked for "
                  "no_such_module_here.py beside the world file, then on sys.path)"),
    "no name": ('kind = "plugin:Nope"', "controller.kind: law 'plugin:Nope': module plugin has no 'Nope'; did you "
                                       "mean 'plugin:Nop'?"),
    "import error": ('kind = "broken:Law"', "controller.kind: law 'broken:Law': importing broken failed: "
                                           "ZeroDivisionError: division by zero (broken.py:1 in <module>)"),
    "wrong parameter": ('kind = "plugin:Nop"\nsize = -1.0', "controller.size: must be > 0, got -1"),
    "step raises": ('kind = "plugin:Raises"', "controller.kind: law 'plugin:Raises': step raised KeyError: 'oops' "
                                             "(plugin.py:12 in step, t = 0 s)"),
    "wrong shape": ('kind = "plugin:Shape"', "controller.kind: law 'plugin:Shape': step must return an (N, 2) = "
                                            "(3, 2) array, got shape (3,)"),
    "non-finite": ('kind = "plugin:Nan"', "controller.kind: law 'plugin:Nan': step returned non-finite values "
                                         "(t = 0.5 s)"),
    "no super().__init__": ('kind = "plugin:NoSuper"', "controller.kind: law 'plugin:NoSuper': NoSuper.__init__ does "
                            "not call super().__init__(context) (Law's own set-up: context, gain, lookahead, leader, "
                            "targets are not set)"),
    "kind as a string": ('kind = "kinds:Law"', "controller.kind: law 'kinds:Law': importing kinds failed: TypeError: "
                         "Parameter('umax'): kind 'float' is not one of float, int, bool, str or \"vectors\"; did you "
                         "mean float (the type, without quotes)? (kinds.py:5 in Mine)"),
    "default out of bounds": ('kind = "bounds:Law"', "controller.kind: law 'bounds:Law': importing bounds failed: "
                              "ValueError: Parameter('umax'): the default -1.0 is not >= 0 (bounds.py:5 in Mine)"),
}
KINDS = """from robotsim.laws import Law, Parameter


class Mine(Law):
    parameters = (Parameter("umax", "float", 1.0, "m/s", "top speed"),)
"""
PLUGIN = '''import numpy as np
from robotsim.laws import Law, Parameter

class Nop(Law):
    """Stands still."""
    parameters = (Parameter("size", float, 1.0, "m", "unused", minimum=0.0, strict_min=True),)
    def step(self, m, time):
        return np.zeros((m.count, 2))

class Raises(Nop):
    def step(self, m, time):
        raise KeyError("oops")

class Shape(Nop):
    def step(self, m, time):
        return np.zeros(m.count)

class Nan(Nop):
    def step(self, m, time):
        return np.full((m.count, 2), np.nan if time >= 0.5 else 0.0)

class NoSuper(Nop):
    def __init__(self, context):
        self.size = context.params["size"]
'''


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_plugin_is_one_line_exit_2_nothing_written(case, tmp_path, capsys, monkeypatch):
    controller, message = BAD[case]
    write_plugins(tmp_path)
    world = write_world(tmp_path, controller)
    out = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    for module in ("plugin", "broken", "kinds", "bounds"):
        monkeypatch.delitem(sys.modules, module, raising=False)
    code = main(["run", str(world), "-o", str(out / "w.mp4"), "--summary", str(out / "w.json"), "-q"])
    err = capsys.readouterr().err
    assert code == 2
    assert err == f"{world}: {message}\n"
    assert not out.exists() or not any(out.iterdir())
    if case not in ("step raises", "wrong shape", "non-finite"):  # what a check finds without running
        assert main(["check", str(world), "-q"]) == 2
        assert capsys.readouterr().err == f"{world}: {message}\n"


def write_plugins(folder):
    (folder / "plugin.py").write_text(PLUGIN)
    (folder / "broken.py").write_text("x = 1 / 0\n")
    (folder / "kinds.py").write_text(KINDS)
    (folder / "bounds.py").write_text(KINDS.replace('"float", 1.0, "m/s", "top speed"',
                                                          'float, -1.0, "m/s", "top speed", minimum=0.0'))


def test_a_users_step_error_keeps_its_traceback_for_python_and_with_verbose(tmp_path, capsys, monkeypatch):
    """From Python the law's own exception is the LawError's cause, traceback and all; `run --verbose` prints
    that traceback before the one line, which names the user's file, line and function."""
    import traceback

    from robotsim.laws import LawError

    write_plugins(tmp_path)
    world = write_world(tmp_path, 'kind = "plugin:Raises"')
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, "plugin", raising=False)
    sim = Simulation(loads(world.read_text(), source=str(world)))
    with pytest.raises(LawError) as info:
        sim.run(0.1)
    cause = info.value.__cause__
    assert isinstance(cause, KeyError)
    last = traceback.extract_tb(cause.__traceback__)[-1]
    assert (os.path.basename(last.filename), last.lineno, last.name) == ("plugin.py", 12, "step")
    line = f"{world}: controller.kind: law 'plugin:Raises': step raised KeyError: 'oops' (plugin.py:12 in step, t = 0 s)"
    assert main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json"), "-q", "--verbose"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):") and 'raise KeyError("oops")' in err
    assert err.splitlines()[-1] == line
    assert main(["run", str(world), "--no-video", "--summary", str(tmp_path / "s.json"), "-q"]) == 2
    assert capsys.readouterr().err == line + "\n"  # without --verbose: the one line


def test_a_parameter_is_checked_where_the_law_is_defined():
    with pytest.raises(ValueError, match=r"^Parameter\('share'\): the default 2.0 is not <= 1$"):
        Parameter("share", float, 2.0, maximum=1.0)
    with pytest.raises(ValueError, match=r"the default 'fast' is not one of slow, steady"):
        Parameter("pace", str, "fast", choices=("slow", "steady"))
    with pytest.raises(TypeError, match=r"kind 'int' is not one of .* did you mean int \(the type"):
        Parameter("hops", "int", 1)
    with pytest.raises(ValueError, match=r"law Twice: parameter 'size' is declared twice"):
        type("Twice", (Law,), {"parameters": (Parameter("size", float, 1.0), Parameter("size", float, 2.0))})
    with pytest.raises(ValueError, match=r"law Common: parameter 'gain' is a common \[controller\] key"):
        type("Common", (Law,), {"parameters": (Parameter("gain", float, 1.0),)})


def test_laws_describes_a_module_law_and_lists_a_plugin_that_cannot_load(tmp_path, capsys, monkeypatch):
    write_plugins(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, "plugin", raising=False)
    assert main(["laws", "plugin:Nop"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("plugin:Nop: Stands still.\n") and "  size (float [> 0]) = 1.0 m: unused" in out
    assert main(["laws", "plugin:Nopp"]) == 2
    assert capsys.readouterr().err == ("robotsim laws: law 'plugin:Nopp': module plugin has no 'Nopp'; did you mean "
                                       "'plugin:Nop'?\n")
    points = {"test_broken": EntryPoint(name="test_broken", value="robotsim_no_such_module:X",
                                        group=registry.ENTRY_POINT_GROUP)}
    monkeypatch.setattr(registry, "_entry_points", lambda: points)
    assert main(["laws", "-q"]) == 0
    assert ("test_broken: cannot be loaded (entry point robotsim_no_such_module:X: loading failed: "
            "ModuleNotFoundError: No module named 'robotsim_no_such_module')") in capsys.readouterr().out


def test_the_example_runs_end_to_end_from_another_directory(tmp_path):
    """examples/finite_time.toml by MODULE:NAME, run from elsewhere: MP4, summary, analyze, plot; finite time."""
    world = ROOT / "examples" / "finite_time.toml"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-m", "robotsim", "run", str(world), "-o", "ft.mp4", "--summary", "ft.json",
                          "--log", "ft.npz"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "converged at t = " in run.stderr and (tmp_path / "ft.mp4").stat().st_size > 10000
    summary = json.loads((tmp_path / "ft.json").read_text())
    assert summary["law"] == "finite_time" and summary["converged"]
    # a law that declares no linear gain gets no linear prediction (robotsim.theory.declared_gain)
    assert summary["theory_applies"] is False and "predicted_meeting_point" not in summary
    assert summary["predicted_rate"] is None
    analyze = subprocess.run([sys.executable, "-m", "robotsim", "analyze", str(world)], cwd=tmp_path, env=env,
                             capture_output=True, text=True)
    assert analyze.returncode == 0 and "declares no gain" in analyze.stdout
    analyze_json = json.loads(subprocess.run([sys.executable, "-m", "robotsim", "analyze", str(world), "--json"],
                                             cwd=tmp_path, env=env, capture_output=True, text=True).stdout)
    plot = subprocess.run([sys.executable, "-m", "robotsim", "plot", "ft.npz", "-q"], cwd=tmp_path, env=env,
                          capture_output=True, text=True)
    assert plot.returncode == 0 and (tmp_path / "ft.png").stat().st_size > 10000
    # finite time: the disagreement falls to 1e-4 of its start far sooner than the linear law's exponential
    # decay at the predicted rate would take, and each decade goes faster than the one before
    log = np.load(tmp_path / "ft.npz")
    t, d = log["time"], log["disagreement"]
    # odd edge terms on an undirected graph: they meet at the average of the initial look-ahead points
    start = log["poses"][0]
    lookahead = load(world).lookahead
    average = (start[:, :2] + lookahead * np.column_stack((np.cos(start[:, 2]), np.sin(start[:, 2])))).mean(axis=0)
    assert np.hypot(*(np.array(summary["final_meeting_point"]) - average)) < 0.03  # m
    reached = [float(t[np.argmax(d < d[0] * 10.0 ** -k)]) for k in (1, 2, 3, 4)]
    from robotsim.theory import predicted_rate

    w = load(world)  # the linear law's rate on the same graph and gain, as the world runs
    rate = predicted_rate(np.linalg.eigvals(np.array(analyze_json["laplacian"])), w.controller.gain, w.sim.control_dt,
                          latency=w.sim.dt)
    linear = np.log(1e4) / -rate
    assert reached[-1] < 0.5 * linear
    steps = np.diff([0.0] + reached)
    assert steps[2] < steps[0] and steps[3] < steps[0]


def test_a_symmetric_graph_written_directed_gets_its_delay_bound_in_the_run_summary_too():
    from robotsim.theory import analyze_world

    world = loads(world_text(graph='kind = "complete"\ndirected = true', safety="enabled = false"), source="d.toml")
    summary = Simulation(world).summary()
    # pi / (2 * 3) for 3 robots, gain 1, in continuous time; the discrete-time bound a little below it
    assert summary["delay_bound_continuous"] == pytest.approx(0.5236, abs=1e-4)
    assert 0.45 < summary["delay_bound"] < summary["delay_bound_continuous"]
    analyzed = analyze_world(world)
    assert analyzed["delay_bound"] == pytest.approx(summary["delay_bound"])
    assert analyzed["delay_bound_continuous"] == pytest.approx(summary["delay_bound_continuous"])


@pytest.mark.parametrize("safety", ["enabled = false", "enabled = true\nmargin = 0.1"])
def test_one_cluster_radius_for_convergence_and_cluster_ratio(safety):
    sim = Simulation(loads(world_text(safety=safety), source="c.toml"))
    sim.run(1.0)
    summary = sim.summary()
    assert summary["cluster_radius"] == pytest.approx(sim.metrics.cluster_radius())
    assert summary["cluster_ratio"] == pytest.approx(1.5 * summary["final_spread"] / summary["cluster_radius"],
                                                     rel=1e-5)


def test_the_summary_is_typed_and_reads_like_a_dict():
    sim = Simulation(loads(world_text(), source="s.toml"))
    result = sim.run(0.5)
    summary = result.summary
    as_dict = summary.to_dict()
    assert json.loads(json.dumps(as_dict)) == as_dict
    assert summary["converged"] is summary.converged and summary["law"] == "rendezvous"
    assert set(summary) == set(as_dict) and "predicted_meeting_point" in as_dict
    assert summary.result_line().startswith("not converged: look-ahead point disagreement")


def test_a_law_that_draws_random_numbers_is_reproducible_and_leaves_sensing_noise_alone():
    @register(name="test_jitter")
    class Jitter(Law):
        """Random steps from the law's own stream."""

        def step(self, m, time):
            return self.context.rng.normal(0.0, 0.05, (m.count, 2))

    text = world_text(controller='kind = "test_jitter"', sensing="noise = 0.01", safety="enabled = false")
    runs = []
    for _ in range(2):
        sim = Simulation(loads(text, source="j.toml"))
        sim.run(0.3)
        runs.append((sim.poses.copy(), sim.sensor.rng.random()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    plain = Simulation(loads(world_text(sensing="noise = 0.01", safety="enabled = false"), source="j.toml"))
    plain.run(0.3)
    assert plain.sensor.rng.random() == runs[0][1]  # the sensing stream drew the same, law or no law


def test_world_files_and_law_declarations_load_with_numpy_only():
    """config and the law registry (shipped laws' parameters included) import no scipy, networkx, pymunk,
    pygame or imageio, so `robotsim check` can stay cheap."""
    code = f"""
import sys, types
for heavy in ("scipy", "networkx", "pymunk", "pygame", "imageio", "imageio_ffmpeg", "matplotlib"):
    sys.modules[heavy] = None  # importing any of them now fails
package = types.ModuleType("robotsim")
package.__path__ = [{str(ROOT / "robotsim")!r}]
sys.modules["robotsim"] = package  # the package without its __init__ (which builds the whole simulator)
from robotsim.config import load
from robotsim.laws import available
print(sorted(available()))
del sys.modules["scipy"]  # config's own overlap check uses scipy's KD-tree (not the laws)
for name in ("paper_fig5_leader_follower", "future_flocking", "paper_fig9_rendezvous"):
    load({str(ROOT / "worlds")!r} + "/" + name + ".toml")
load({str(ROOT / "examples" / "finite_time.toml")!r})
assert not any(name in sys.modules for name in ("networkx", "pymunk", "pygame", "imageio_ffmpeg", "matplotlib")
               if sys.modules.get(name) is not None)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "'flocking', 'leader_follower', 'rendezvous'" in done.stdout


def test_pictures_draw_what_the_law_drives_and_the_predicted_point_on_top(tmp_path):
    import dataclasses

    from robotsim import logs
    from robotsim.plots import figure
    from robotsim.scene import make_renderer, scene_of

    path = ROOT / "worlds" / "future_unbalanced.toml"
    world = loads(path.read_text().replace("duration = 15.0", "duration = 1.0"), source=str(path))
    sim = Simulation(world)
    result = sim.run()
    fig = figure(logs.RunLog(result.recorder.arrays(), logs.world_dict(world), result.summary))
    paths = next(ax for ax in fig.axes if ax.get_title().startswith("paths"))
    assert "look-ahead point" in paths.get_title()
    dotted = [line for line in paths.get_lines() if line.get_linestyle() == ":"]
    assert len(dotted) == sim.count  # one look-ahead path per robot, beside the centres'
    star = next(line for line in paths.get_lines() if line.get_marker() == "*")
    assert star.get_zorder() > max(line.get_zorder() for line in paths.get_lines() if line is not star)
    np.testing.assert_allclose(star.get_xydata()[0], result.summary["predicted_meeting_point"])
    scene = scene_of(sim)  # the video: the same points, and the predicted point as the target
    np.testing.assert_allclose(scene.points, sim.driven())
    assert scene.target == tuple(result.summary["predicted_meeting_point"])
    renderer = make_renderer(world, 320, 192)
    with_points = renderer.frame(scene)
    without = renderer.frame(dataclasses.replace(scene, points=None))
    assert (with_points != without).any()
    small = Simulation(loads(world_text(), source="w.toml"))  # look-ahead inside the bodies: no dots
    assert scene_of(small).points is None


def test_installed_package_entry_point_found_without_patching(tmp_path):
    """A law installed as a package (a real dist-info with entry_points.txt on the path) is listed by
    `robotsim laws` and runs by its entry-point name, through importlib.metadata as pip would leave it."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "robotsim_ep_plugin.py").write_text(
        "import numpy as np\nfrom robotsim.laws import Law, HEADINGS\n\n"
        "class Spin(Law):\n    '''Everyone turns in place (an installed plugin).'''\n    quantity = HEADINGS\n"
        "    def step(self, m, time):\n        u = np.zeros((m.count, 2))\n        u[:, 1] = 0.1\n        return u\n")
    info = site / "robotsim_ep_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: robotsim-ep-plugin\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[robotsim.laws]\nep_spin = robotsim_ep_plugin:Spin\n")
    world = tmp_path / "w.toml"
    world.write_text(world_text(controller='kind = "ep_spin"', safety="enabled = false",
                                sim="dt = 0.01\nduration = 0.5"))
    env = {**os.environ, "PYTHONPATH": str(site), "SDL_VIDEODRIVER": "dummy"}
    listed = subprocess.run([sys.executable, "-m", "robotsim", "laws"], capture_output=True, text=True, env=env,
                            cwd=tmp_path, timeout=120)
    assert listed.returncode == 0, listed.stderr
    assert "ep_spin: Everyone turns in place (an installed plugin)." in listed.stdout
    ran = subprocess.run([sys.executable, "-m", "robotsim", "run", str(world), "--no-video", "--quiet",
                          "--summary", str(tmp_path / "s.json")], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=120)
    assert ran.returncode == 0, ran.stderr
    summary = json.loads((tmp_path / "s.json").read_text())
    assert all(h != 0 for h in summary["final_headings"])
    assert summary["law"] == "ep_spin"  # the name it was installed under (the class has none of its own)


def test_condition_formats_its_sentence_once_and_only_when_read():
    from robotsim.laws import Condition

    calls = []
    condition = Condition(False, numbers={"disagreement": 1.0}, explain=lambda: calls.append(1) or "why not")
    assert calls == [] and condition.numbers == {"disagreement": 1.0}
    assert condition.how == "why not" and condition.how == "why not"
    assert calls == [1]
    assert Condition(True, "met").how == "met"
    assert condition == Condition(False, "why not", {"disagreement": 1.0})


@pytest.mark.parametrize("world", ["paper_fig9_rendezvous", "paper_fig5_leader_follower"])
def test_convergence_test_formats_no_message_per_step(world):
    """The per-step test computes numbers only; the sentence appears, the same, when the summary asks."""
    from robotsim.config import load

    sim = Simulation(load(ROOT / "worlds" / f"{world}.toml"), record=False)
    lasts = []
    for _ in range(30):
        sim.step()
        lasts.append(sim.metrics.last)
    assert not any(c.formatted for c in lasts[:-1])  # never formatted
    summary = sim.summary()
    assert summary["convergence"].startswith(lasts[-1].how) and lasts[-1].how


class ForwardSpeeds(Law):
    """Each robot moves at the mean reported forward speed of its neighbours (reads m.sender_speed)."""

    seen: list = []

    def step(self, m, time):
        ForwardSpeeds.seen.append((m.sender.copy(), m.sender_speed.copy()))
        mean = edge_sum(m, m.sender_speed) / np.maximum(m.in_degree, 1e-12)
        return np.column_stack((0.1 + 0.0 * mean, np.zeros(m.count)))


class DeclaredForwardSpeeds(ForwardSpeeds):
    """ForwardSpeeds, declaring what it reads."""

    reports = frozenset({"sender_speed"})


def test_a_law_that_reads_an_undeclared_report_gets_one_error_naming_the_field(tmp_path, capsys):
    register(ForwardSpeeds, name="test_forward_speeds")
    world = write_world(tmp_path, 'kind = "test_forward_speeds"')
    sim = Simulation(load(world))
    with pytest.raises(Exception, match=r"law ForwardSpeeds reads Measurements.sender_speed, which it does not "
                                        r"declare.*add 'sender_speed' to its reports") as caught:
        sim.step()
    assert "\n" not in str(caught.value)
    assert main(["run", str(world), "--no-video", "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sender_speed" in err and "reports" in err, err


def test_a_law_that_declares_a_report_gets_each_senders_speed():
    register(DeclaredForwardSpeeds, name="test_declared_forward_speeds")
    sim = Simulation(loads(world_text(controller='kind = "test_declared_forward_speeds"', safety="enabled = false"),
                           source="d.toml"), record=False)
    checked = 0
    for _ in range(20):
        speeds = sim.speeds.copy()
        ForwardSpeeds.seen.clear()
        sim.step()
        (sender, reported), = ForwardSpeeds.seen
        np.testing.assert_allclose(reported, speeds[sender], rtol=0, atol=1e-12)
        checked += int(np.count_nonzero(reported))
    assert checked > 0
    m = sim.measure()
    assert m.gathered("sender_speed") and not m.gathered("sender_budget") and not m.gathered("near_radius")


@pytest.mark.parametrize("safety", [False, True])
def test_a_rendezvous_run_gathers_only_what_the_law_and_the_safety_filter_declare(safety):
    from robotsim.sensing import UndeclaredReport

    sim = Simulation(loads(world_text(safety=f"enabled = {str(safety).lower()}"), source="r.toml"), record=False)
    sim.step()
    m = sim.measure()
    assert type(sim.law).reports == {"sender_budget"}
    assert m.gathered("sender_budget") and len(m.sender_budget) == len(m.sender)
    assert not m.gathered("sender_speed") and not m.gathered("sender_turn_rate")
    # robots all alike: the filter knows each pair's radii and speeds from its own, so it reads no report
    assert not m.gathered("near_radius") and not m.gathered("near_max_speed")
    with pytest.raises(UndeclaredReport, match="Measurements.sender_turn_rate"):
        m.sender_turn_rate * 2.0
    with pytest.raises(UndeclaredReport, match="Measurements.sender_speed"):
        np.minimum(m.speed[m.sender], m.sender_speed)
    # robots of two sizes: the filter reads the neighbours' radii and speeds while it is on
    mixed = Simulation(loads(world_text(robots="".join(f"\n[[robots]]\nposition = [{1 + 0.5 * k}, 1.0]\n"
                                                       f"radius = {0.15 if k == 3 else 0.1}\n" for k in range(4)),
                                        safety=f"enabled = {str(safety).lower()}"), source="m.toml"), record=False)
    assert mixed.measure().gathered("near_radius") == mixed.measure().gathered("near_max_speed") == safety
    mixed.set_safety(not safety)  # the filter's fields follow the switch
    assert mixed.measure().gathered("near_radius") != safety
    mixed.remove_robot(3)  # the robots left are alike again: nothing to read
    assert not mixed.measure().gathered("near_radius")


def test_reports_must_name_report_fields():
    with pytest.raises(TypeError, match="reports must be a frozenset of sender_speed"):
        type("Typo", (Law,), {"reports": frozenset({"sender_sped"}), "__doc__": "x"})
