"""The Python module against independent expectations: the command line's
own files, Pillow's PNG decoder, the render's ground truth, the paper's
formulas, and the closed loop's physics held by a Python controller."""

import json
import math
import threading

import numpy as np
import pytest
from PIL import Image

import tidemark


def without_timing(report):
    report = dict(report)
    report.pop("timing")
    return report


# --- the same core as the command line --------------------------------------


def test_a_mission_stepped_from_python_reports_what_the_cli_reports(cli, scenes, tmp_path):
    scene = scenes / "two_hop.ron"
    out = tmp_path / "report.json"
    cli("run", scene, "--localization", "projected", "--seed", 2, "--report", out)
    expected = json.loads(out.read_text())

    mission = tidemark.Mission(scene, localization="projected", seed=2)
    ticks = 0
    while not mission.finished:
        mission.step(100)
        ticks += 100
    report = mission.report()

    planned = len(tidemark.plan(tidemark.Scene.load(scene)))
    assert report["success"] and report["actions_done"] == planned
    assert without_timing(report) == without_timing(expected)
    # The JSON text too, but for the wall time.
    assert without_timing(json.loads(mission.report_json())) == without_timing(expected)


def test_plan_and_check_agree_with_the_cli(cli, scenes, tmp_path):
    scene = tidemark.Scene.load(scenes / "wall.ron")
    out = tmp_path / "plan.json"
    cli("plan", scenes / "wall.ron", "--out", out)
    plan = tidemark.plan(scene)
    assert plan.to_json() == out.read_text()
    assert json.loads(plan.to_json())["actions"] == plan.actions
    assert len(plan) == plan.summary["steps"]

    loaded = tidemark.Plan.load(out, scene)
    verdict = tidemark.check(scene, loaded)
    done = cli("check", scenes / "wall.ron", out, "--json")
    assert verdict == json.loads(done.stdout)
    # Every action has its steps (a marker move two: pickup and drop).
    steps = verdict["step_checks"]
    assert verdict["feasible"] and verdict["steps"] == len(plan)
    assert {s["action"] for s in steps} == set(range(len(plan)))
    # The product of the steps' probabilities, as the checker defines it.
    product = math.prod(s["probability"] for s in steps)
    assert verdict["p_success"] == pytest.approx(product, rel=1e-12)


def test_a_scene_reads_as_its_file_says(scenes):
    scene = tidemark.Scene.load(scenes / "two_hop.ron")
    assert scene.name == "two_hop"
    assert len(scene.slots) == 14 and len(scene.markers) == 3
    assert scene.family == "aruco-original"
    assert scene.marker_size == pytest.approx(0.1143)
    camera = scene.camera
    assert (camera["width"], camera["height"]) == (1440, 1080)
    # A marker's face: its cell times the grid's pitch, on the plate.
    pitch, _ = scene.grid
    i, j, _ = scene.markers[0]["start"]
    face = scene.marker_face(0)
    assert face[:2] == pytest.approx([i * pitch, j * pitch])
    assert scene.supply == []


def test_a_pallet_plan_is_checked_as_the_cli_checks_it(cli, scenes):
    # Our own fixtures in the authors' formats: a pallet's blocks moved.
    data = scenes.parent / "tests" / "data"
    scene = tidemark.Scene.load(data / "pallet.ron")
    assert scene.supply == [(2, 2, 0), (3, 2, 0), (2, 2, 1), (3, 2, 1)]
    verdict = tidemark.check(scene, data / "pallet_unload_plan.json")
    assert (verdict["block_moves"], verdict["marker_moves"]) == (4, 1)
    out = cli("check", data / "pallet.ron", data / "pallet_unload_plan.json", "--json")
    assert json.loads(out.stdout)["p_success"] == verdict["p_success"]
    # Where the scene has a supply the planner plans supply trips: each
    # placement a block moved from the depot, as the CLI plans it.
    depot = tidemark.Scene.load(data / "depot.ron")
    plan = tidemark.plan(depot)
    kinds = [a["kind"] for a in plan.actions]
    assert kinds.count("move_block") == 8 and "place_block" not in kinds
    out = cli("plan", data / "depot.ron", "--json")
    assert json.loads(out.stdout)["block_moves"] == 8


# --- frames ---------------------------------------------------------------


@pytest.fixture(scope="module")
def rendered(cli, scenes, tmp_path_factory):
    """Two frames of two_hop from the CLI (PNG and sidecar) and from Python."""
    out = tmp_path_factory.mktemp("frames")
    cli("render", scenes / "two_hop.ron", "--out", out, "--frames", 2, "--seed", 5)
    shots = list(tidemark.render(scenes / "two_hop.ron", frames=2, seed=5))
    return out, shots


def test_a_frame_rendered_from_python_is_the_png_the_cli_writes(rendered):
    out, shots = rendered
    assert len(shots) == 2
    for n, (image, sidecar) in enumerate(shots):
        assert image.dtype == np.uint8 and image.shape == (1080, 1440)
        png = np.asarray(Image.open(out / f"frame_{n:06}.png"))
        assert png.shape == image.shape
        assert np.array_equal(png, image)
        assert sidecar == json.loads((out / f"frame_{n:06}.json").read_text())


def test_detect_finds_the_markers_the_sidecar_lists(rendered, scenes):
    _, shots = rendered
    scene = tidemark.Scene.load(scenes / "two_hop.ron")
    checked = 0
    for image, sidecar in shots:
        found = {d["id"]: d for d in tidemark.detect(image, camera=scene)}
        for truth in sidecar["markers"]:
            if truth["occluded"] or truth["side_px"] < 20:
                continue
            assert truth["id"] in found, f"marker {truth['id']} not found"
            corners = np.array(found[truth["id"]]["corners"])
            assert np.abs(corners - np.array(truth["corners_px"])).max() < 0.5
            checked += 1
        # Nothing found that the truth does not list.
        assert set(found) <= {m["id"] for m in sidecar["markers"]}
    assert checked >= 2


def test_detect_takes_colour_and_refuses_a_wrong_size(rendered, scenes):
    _, shots = rendered
    image, _ = shots[0]
    colour = np.repeat(image[:, :, None], 3, axis=2)
    mono = [d["id"] for d in tidemark.detect(image)]
    assert [d["id"] for d in tidemark.detect(colour)] == mono
    with pytest.raises(tidemark.TidemarkError, match="calibrated for 1440x1080"):
        tidemark.detect(image[:100, :100])
    assert tidemark.detect(np.zeros((1080, 1440), np.uint8)) == []


# --- the noise model ------------------------------------------------------


def test_predicted_covariance_points_along_the_marker_and_gives_c_star():
    model = tidemark.NoiseModel.default()
    position = np.array([0.15, -0.1, 0.6])
    sigma = model.predict(position)
    assert sigma.shape == (3, 3) and np.allclose(sigma, sigma.T)
    # Algorithm 2: Σ is symmetric about the marker's position vector, which
    # is an eigenvector; the two eigenvalues across it are equal.
    along = position / np.linalg.norm(position)
    lam = along @ sigma @ along
    assert np.allclose(sigma @ along, lam * along, rtol=0, atol=1e-12)
    values = np.linalg.eigvalsh(sigma)
    across = [v for v in values if abs(v - lam) > 1e-15]
    assert len(across) == 2 and across[0] == pytest.approx(across[1], rel=1e-9)
    # Eq. 1: C* = erf(α / (√λ* √2))³.
    alpha = 0.02
    expected = math.erf(alpha / (math.sqrt(values.max()) * math.sqrt(2))) ** 3
    # (The library's closed-form eigenvalues agree with LAPACK's to about
    # 1e-9 where two of them are equal, as here.)
    assert tidemark.certainty(sigma, alpha) == pytest.approx(expected, rel=1e-8)
    assert model.predict([0.0, 0.0, -1.0]) is None


# --- driving by hand --------------------------------------------------------


def rotation(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_a_python_controller_holds_the_vehicle_over_a_marker(scenes):
    scene = tidemark.Scene.load(scenes / "hover_fusion.ron")
    mission = tidemark.Mission(scene, localization="projected", manual=True, time_limit=40.0)
    state = mission.step()
    # Over marker 0, at the height the vehicle starts at.
    target = scene.marker_face(0)
    target[2] = state["truth"]["position"][2]
    errors = []
    while not state["finished"]:
        belief = state["belief"]
        # Proportional on the belief's position error, damped by its
        # velocity; the force turned into the body frame; yaw held at 0.
        force = 150.0 * (target - belief["position"]) - 60.0 * belief["velocity"]
        r = rotation(belief["quaternion"])
        yaw = math.atan2(r[1, 0], r[0, 0])
        body = r.T @ force
        mission.act(wrench=[*body, 0.0, 0.0, -2.0 * yaw])
        state = mission.step()
        if state["time"] > 10.0:
            errors.append(np.linalg.norm(state["truth"]["position"] - target))
    # 30 s held, after 10 s to get there from where it starts (20 cm away).
    assert len(errors) >= 0.95 * 30 / 0.03
    assert max(errors) < 0.02
    assert mission.report()["actions_planned"] == 0


def test_step_reports_the_sensors_and_the_state(scenes):
    mission = tidemark.Mission(scenes / "hover_fusion.ron", localization="rendered", size=(360, 270))
    first = mission.step()["time"]
    state = mission.step(20)
    # A control tick is 0.03 s.
    assert state["time"] == pytest.approx(first + 20 * 0.03)
    image = state["camera"]
    assert image is not None and image.shape == (270, 360) and image.dtype == np.uint8
    truth = state["truth"]["position"]
    assert state["depth"] == pytest.approx(truth[2], abs=0.05)
    assert np.linalg.norm(state["attitude"]) == pytest.approx(1.0)
    estimate = state["estimate"]
    assert estimate is not None and estimate["covariance"].shape == (3, 3)
    assert 0.0 < estimate["certainty"] <= 1.0
    assert np.linalg.norm(estimate["position"] - truth) < 0.05
    assert state["markers_in_view"] == 2 and sorted(estimate["markers"]) == [0, 1]
    assert state["phase"] == "station"
    assert isinstance(state["events"], list)


def test_the_gym_wrapper_scores_the_true_distance(scenes):
    from tidemark.gym import HoldEnv

    env = HoldEnv(scenes / "hover_fusion.ron", duration=3.0)
    obs, info = env.reset(seed=4)
    assert obs.shape == (7,)
    # The observation is the belief's error to the target.
    assert np.allclose(obs[:3], info["belief"]["position"] - env.target)
    steps, truncated, terminated = 0, False, False
    while not (truncated or terminated):
        obs, reward, terminated, truncated, info = env.step(np.zeros(6))
        distance = np.linalg.norm(info["truth"]["position"] - env.target)
        assert reward == pytest.approx(-distance)
        steps += 1
    assert truncated and not terminated
    assert steps == pytest.approx(3.0 / 0.03, abs=2)


# --- errors ---------------------------------------------------------------


def test_a_bad_scene_raises_with_the_cli_message(cli, tmp_path, scenes):
    text = (scenes / "wall.ron").read_text().replace("altitude:", "altitude: -", 1)
    bad = tmp_path / "bad.ron"
    bad.write_text(text)
    done = cli("plan", bad, check=False)
    assert done.returncode != 0
    message = done.stderr.strip().removeprefix("error: ")
    with pytest.raises(tidemark.TidemarkError) as raised:
        tidemark.Scene.load(bad)
    assert str(raised.value) == message
    assert isinstance(raised.value, ValueError)
    assert str(bad) in message

    missing = tmp_path / "missing.ron"
    with pytest.raises(ValueError, match="missing.ron"):
        tidemark.Mission(missing)


def test_bad_arguments_raise_and_name_the_keyword(scenes):
    scene = tidemark.Scene.load(scenes / "hover_fusion.ron")
    with pytest.raises(tidemark.TidemarkError, match="localization = gpu"):
        tidemark.Mission(scene, localization="gpu")
    with pytest.raises(tidemark.TidemarkError, match="time_limit"):
        tidemark.Mission(scene, localization="projected", time_limit=-1.0)
    with pytest.raises(tidemark.TidemarkError, match="control_noise"):
        tidemark.Mission(scene, localization="projected", control_noise="stormy")
    mission = tidemark.Mission(scene, localization="projected")
    with pytest.raises(tidemark.TidemarkError, match="manual"):
        mission.act(wrench=[0.0] * 6)
    manual = tidemark.Mission(scene, localization="projected", manual=True)
    with pytest.raises(tidemark.TidemarkError, match="must have 6"):
        manual.act(wrench=[1.0, 2.0])
    with pytest.raises(tidemark.TidemarkError, match="exactly one"):
        manual.act(wrench=[0.0] * 6, setpoint=[0.0, 0.0, 1.0])
    with pytest.raises(tidemark.TidemarkError, match="frames"):
        tidemark.render(scene, frames=0)


# --- threads --------------------------------------------------------------


def test_a_mission_running_in_a_thread_leaves_the_interpreter_free(scenes):
    # While one thread is inside `run()`, another steps a second mission: it
    # can only if `run()` released the interpreter lock (holding it, the
    # second thread would get at most the one switch interval, about 5 ms,
    # before the call begins).
    scene = tidemark.Scene.load(scenes / "hover_fusion.ron")
    long = tidemark.Mission(scene, localization="projected", manual=True, time_limit=900.0)
    other = tidemark.Mission(scene, localization="projected", manual=True, time_limit=1e6)
    inside = threading.Event()
    done = threading.Event()

    def work():
        inside.set()
        long.run()
        done.set()

    thread = threading.Thread(target=work)
    thread.start()
    inside.wait()
    steps = 0
    while not done.is_set():
        other.step()
        steps += 1
    thread.join()
    assert long.finished and long.time >= 900.0
    # 900 simulated seconds take the core about 2 s; a step about 0.2 ms.
    assert steps > 1000
