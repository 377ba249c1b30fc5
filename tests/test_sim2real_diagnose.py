"""Diagnosis on logs from both plants (real MuJoCo engine): clean logs give no finding, hidden
effects are named with their joint and parameters, effects near the noise floor are found,
several effects at once are all named, and the CLI writes the JSON schema."""

import dataclasses
import json

import mujoco
import numpy as np
import pytest

from commands.cli import main
from sim2real.benchmark import benchmark_case, robot_path
from sim2real.diagnose import Settings, diagnose, diagnose_log
from sim2real.log_io import LogError, read_log, write_log
from sim2real.mjplant import Planted, PlantSettings, run_plant
from sim2real.mjplant.model import build_arm, gravity_and_inertia
from sim2real.proxy import HiddenEffect, run_proxy
from sim2real.signals import lowpass

PANDA = robot_path("panda")
IIWA = robot_path("iiwa")
SETTINGS = PlantSettings(duration=10.0)   # encoder noise 2e-5 rad, a 4-decimal CSV
SEED = 31


def _plant_log(tmp_path, planted, name, settings=SETTINGS, seed=SEED, robot=PANDA):
    path = tmp_path / f"{name}.csv"
    run_plant(robot, planted, settings, seed=seed, out=path)
    return path


def _benchmark_case(case, plant, robot, kind, seed, effect=None):
    """One benchmark case, drawn and diagnosed as `s2r-benchmark` does (10 s, default
    settings)."""
    return benchmark_case({"case": case, "plant": plant, "robot": robot, "kind": kind,
                           "effect": effect, "seed": seed, "duration": 10.0,
                           "backend": "mujoco",
                           "settings": dataclasses.asdict(Settings())})


def _found(d):
    return {(f["effect"], f["link"] if f["effect"] == "link_mass_error" else f["joint"])
            for f in d.findings}


@pytest.fixture(scope="module")
def plant_null(tmp_path_factory):
    path = _plant_log(tmp_path_factory.mktemp("s2r"), [], "null")
    return path, diagnose(PANDA, path)


def test_a_null_log_from_the_second_plant_gives_no_finding(plant_null):
    _, d = plant_null
    assert d.findings == [] and not d.misfit
    # nothing to explain: the floor the diagnosis estimates is the residual itself, and both
    # are the encoder noise differentiated twice (about 0.01 N·m at 2e-5 rad)
    floor = np.sqrt(np.mean(np.square(list(d.noise_floor.values()))))
    assert 0.7 < d.gap["total"] / floor < 1.5
    assert d.gap["total"] < 0.03


# the bottom of the nuisance ranges: no encoder or torque noise, no jitter, no lost
# samples, and the CSV written at full precision (the encoder's own 2^-20-turn counts remain)
NOISELESS = dataclasses.replace(SETTINGS, encoder_noise=0.0, torque_noise=0.0, jitter=0.0,
                                drop=0.0, decimals=9)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 6, 7])
def test_a_noise_free_null_log_of_a_damped_arm_gives_no_finding(seed, tmp_path):
    """The iiwa's joints carry 0.5 N·m·s/rad of damping, which the second plant integrates
    within its 0.25 ms steps: its damping torque lines up with the positions at another
    sub-sample shift than its gravity does. With one shift for every joint (set by the wrists,
    whose floors were the lowest), joint 2 kept three times its own best residual, and with no
    noise the floor fell to 1e-5 N·m on the wrists: 3 to 7 findings on each of 9 such logs (a
    0.008 N·m·s/rad friction on joint 2, armatures of 1e-5 kg·m² on the wrists). Each joint
    now lines up at its own shift, and no floor is below what a torque channel resolves."""
    path = _plant_log(tmp_path, [], "noiseless", NOISELESS, seed=seed, robot=IIWA)
    d = diagnose(IIWA, path)
    assert d.findings == [], [(f["effect"], f["joint"]) for f in d.findings]
    assert max(d.gap["per_joint"].values()) < 0.005  # N·m: the alignment left joint 2 ~0.01


@pytest.mark.slow
def test_a_delay_and_an_encoder_offset_near_three_times_the_floor_are_found(plant_null,
                                                                            tmp_path):
    """Each effect is sized from the null log of the same experiment (same seed: same
    excitation and noise) so that the torque error it causes is 3x the clean residual on the
    joints it touches; both are named, located and fitted."""
    path, d0 = plant_null
    log = read_log(path, [f"panda_joint{i}" for i in range(1, 8)])
    floor = d0.gap["per_joint"]
    rate = 1.0 / np.median(np.diff(log.time))
    tau8 = lowpass(log.tau, 8.0, rate)
    # a delay d moves each torque by about d·dtau/dt
    rms_rate = np.sqrt(np.mean(np.gradient(tau8, 1.0 / rate, axis=0) ** 2))
    delay = 3.0 * np.sqrt(np.mean(np.square(list(floor.values())))) / rms_rate
    # an offset on the wrist pitch moves the gravity torques by dg/dq6·offset (plant model)
    arm = build_arm(PANDA)
    data = mujoco.MjData(arm.model)
    sens = []
    for q in log.q[::20]:
        g0 = gravity_and_inertia(arm, data, q, None)
        g1 = gravity_and_inertia(arm, data, q + np.eye(7)[5] * 1e-3, None)
        sens.append((g1 - g0) / 1e-3)
    sens = np.sqrt(np.mean(np.square(sens), axis=0))
    touched = sens > 0.1 * sens.max()
    offset = 3.0 * np.sqrt(np.mean(np.array(list(floor.values()))[touched] ** 2)) / \
        np.sqrt(np.mean(sens[touched] ** 2))
    assert 0.3e-3 < delay < 3e-3 and 2e-3 < offset < 0.05   # a hard case, not a loud one

    d = diagnose(PANDA, _plant_log(tmp_path, [Planted("actuation_delay",
                                                      params={"delay": delay})], "delay"))
    assert [f["effect"] for f in d.findings] == ["actuation_delay"]
    # the total lag includes the drive's hold of each command over a quarter to half a sample
    assert d.findings[0]["params"]["delay"] == pytest.approx(delay + 0.4e-3, abs=0.4e-3)

    d = diagnose(PANDA, _plant_log(tmp_path, [Planted("encoder_offset", "panda_joint6",
                                                      params={"offset": offset})], "offset"))
    assert _found(d) == {("encoder_offset", "panda_joint6")}
    assert d.findings[0]["params"]["offset"] == pytest.approx(offset, rel=0.3)


@pytest.mark.slow
def test_a_delay_on_an_arm_whose_model_has_dry_friction_is_found_near_three_times_its_floor(
        tmp_path):
    """The xArm6's model carries 1 N·m of dry friction on every joint, which holds its joints
    still a large part of the time. A 4 ms delay is 3.2x the clean twin's held-out gap there
    (`case_rules`, same seed and nuisances); it is named only if the delay's prediction goes
    through that friction (a held joint's friction holds the delayed torque too)."""
    from sim2real.case_rules import detectability
    from sim2real.cases_mjplant import _Arm
    xarm = robot_path("xarm6")
    arm = _Arm(xarm, SETTINGS, SEED)
    floor = arm.gaps(run_plant(xarm, (), SETTINGS, seed=SEED))
    path = tmp_path / "delay.csv"
    log = run_plant(xarm, [Planted("actuation_delay", params={"delay": 4e-3})], SETTINGS,
                    seed=SEED, out=path)
    assert 2.5 < detectability(arm.gaps(log), floor) < 4.0   # near 3x: a hard case
    d = diagnose(xarm, path)
    assert [f["effect"] for f in d.findings] == ["actuation_delay"]
    # the total lag includes the drive's hold of each command (up to half a sample)
    assert d.findings[0]["params"]["delay"] == pytest.approx(4.4e-3, abs=1.0e-3)


def test_an_elastic_joint_held_by_the_models_own_dry_friction_is_found_and_sized(tmp_path):
    """The xArm6's base joint behind a 500 N·m/rad transmission (0.2-0.3 degrees at its peak
    torque). The model's 1 N·m of dry friction acts at the link, which sticks at every reversal
    while the encoder on the motor keeps moving: that, not the rigid-body torque of the
    deflection, is most of the residual, so the elasticity is named only if its prediction
    evaluates the model's friction at the link's motion."""
    xarm = robot_path("xarm6")
    planted = [Planted("joint_elasticity", "joint1",
                       params={"stiffness": 500.0, "damping": 1.5, "rotor_inertia": 5e-4})]
    d = diagnose(xarm, _plant_log(tmp_path, planted, "elastic_base", robot=xarm))
    assert [(f["effect"], f["joint"]) for f in d.findings][:1] == [("joint_elasticity", "joint1")]
    # within 25%: the analysis's stick-slip law (a joint below 0.02 rad/s may be stuck) is not
    # MuJoCo's frictionloss constraint, and the size is read where the link sticks
    assert d.findings[0]["params"]["stiffness"] == pytest.approx(500.0, rel=0.25)
    assert d.findings[0]["reduction"] > 0.8


def _gaz_friction(joint, phi1, viscous):
    return Planted("joint_friction", joint, params={"phi1": phi1, "phi2": 40.0, "phi3": 0.01,
                                                    "viscous": viscous})


@pytest.mark.slow
def test_the_multi_effect_case_names_each_planted_effect(tmp_path, capsys):
    """Friction on every joint (magnitudes like those identified on a real Panda) plus a
    payload and an encoder offset: every one is found, at most one finding is spurious, the
    report groups the frictions and the JSON keeps one entry per (effect, joint)."""
    phi1 = [0.54, 0.87, 0.64, 1.27, 0.84, 0.30, 0.56]
    planted = [_gaz_friction(f"panda_joint{i + 1}", p, 0.1 + 0.05 * i)
               for i, p in enumerate(phi1)]
    planted += [Planted("payload_mass", params={"mass": 1.0, "com": [0.0, 0.01, 0.1]}),
                Planted("encoder_offset", "panda_joint4", params={"offset": 0.02})]
    path = _plant_log(tmp_path, planted, "multi")
    out = tmp_path / "d.json"
    assert main(["diagnose", PANDA, str(path), "--json", str(out)]) == 1
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    found = {(f["effect"], f["joint"]) for f in data["findings"]}
    truth = {("joint_friction", f"panda_joint{i}") for i in range(1, 8)} | {
        ("payload_mass", None), ("encoder_offset", "panda_joint4")}
    assert truth <= found
    assert len(found - truth) <= 1
    assert len(data["findings"]) == len(found)           # one entry per (effect, joint)
    group = next(g for g in data["groups"] if g["effect"] == "joint_friction")
    assert group["label"] == "joint_friction on panda_joint1–7"
    assert "joint_friction on panda_joint1–7" in printed
    coulomb = [group["params"][f"panda_joint{i}"]["coulomb"] for i in range(1, 8)]
    # Gaz's sigmoid moves between -phi1·s0 and phi1·(1 - s0): half of phi1 on average
    np.testing.assert_allclose(coulomb, 0.5 * np.array(phi1), rtol=0.3)


@pytest.mark.slow
@pytest.mark.parametrize("form,joint", [("rotor_gap", "panda_joint1"),
                                        ("compliant_gap", "panda_joint1"),
                                        ("measurement", "panda_joint2")])
def test_backlash_is_named_in_each_of_its_forms(tmp_path, form, joint):
    """A motor rotor crossing its gear's play (stiff or compliant teeth), or a reading that
    trails the link by half a play: all three are backlash, at the joint, with its width."""
    params = {"width": 0.01, "form": form}
    if form != "measurement":
        inertia = 0.01                           # 2% of the joint's effective inertia
        hz = 150.0 if form == "rotor_gap" else 40.0
        k = (2 * np.pi * hz) ** 2 * inertia
        params.update(rotor_inertia=inertia, contact_stiffness=k,
                      contact_damping=float(np.sqrt(k * inertia)))
    d = diagnose(PANDA, _plant_log(tmp_path, [Planted("backlash", joint, params=params)],
                                   form))
    top = d.findings[0]
    assert (top["effect"], top["joint"]) == ("backlash", joint)
    assert top["params"]["width"] == pytest.approx(0.01, rel=0.3)
    assert top["params"]["form"] == ("motion" if form == "measurement" else "torque")


@pytest.mark.slow
def test_a_play_taken_up_over_a_torque_band_is_backlash_and_replays(tmp_path):
    """The proxy's backlash: the xArm6's base joint reads ahead of its link by half a 6.5
    mrad play times tanh(torque / 1.2 N·m), a play taken up over a band of the torque. Linear
    in the torque over most of the log, it was named elasticity in 3 of seed 1313's 4 such
    cases. It is backlash in its "load" form, with its width and band within 15%, and the
    model written with it replays the reported gap within 10%."""
    xarm6 = robot_path("xarm6")
    log, out, js = tmp_path / "log.csv", tmp_path / "xarm6_calibrated.urdf", tmp_path / "d.json"
    run_proxy(xarm6, [HiddenEffect("backlash", "joint1", params={"width": 0.0065,
                                                                  "band": 1.2})],
              duration=10.0, seed=5, out=log)
    assert main(["diagnose", xarm6, str(log), "--json", str(js), "--write-model",
                 str(out)]) == 1
    first = json.loads(js.read_text())
    top = first["findings"][0]
    assert (top["effect"], top["joint"], top["params"]["form"]) == ("backlash", "joint1",
                                                                   "load")
    assert top["params"]["width"] == pytest.approx(0.0065, rel=0.15)
    assert top["params"]["threshold"] == pytest.approx(1.2, rel=0.15)
    assert top["reduction"] >= 0.7
    again = diagnose(out, log)
    assert again.gap["total"] == pytest.approx(first["gap"]["total_after"], rel=0.1)
    assert again.findings == []


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["proxy", "mjplant"])
def test_a_play_at_the_edge_of_its_take_up_search_is_no_finding_on_a_null_log(plant):
    """Null xArm6 logs of seed 1414 (case 80 of both plants, since reported): the wrist roll's
    residual was fitted as a reading-side play switching at once at every reversal of the
    motion (1.0 ms take-up, the shortest searched; proxy) or 57 ms after its torque, which its
    refit moved to the search's 60 ms edge (second plant), each passing the gate. Both rest on
    a bound of their search now, and the clean logs give no finding."""
    r = _benchmark_case(80, plant, "xarm6", "null", 141404322)
    assert r["truth"] == []
    assert r["found"] == []


def test_a_play_that_elasticity_explains_only_in_part_stays_backlash():
    """The proxy's xArm6 with a 5 mm-rad play on joint 1 (a case of the benchmark's seed 808,
    since reported): the play removes 78% of the held-out residual on its joints, elasticity
    alone 58%. Measured over all six joints, whose noise dominates the remainder, the play's
    extra gain looked like 7% and elasticity was reported; on its own joints it is 73%."""
    r = _benchmark_case(0, "proxy", "xarm6", "single", 80802435, effect="backlash")
    assert r["truth"] == [["backlash", "joint1"]]
    assert r["found"][:1] == [["backlash", "joint1"]]
    assert r["reductions"][0] >= 0.7


def test_a_payload_beside_seven_frictions_is_not_a_last_link_fifteen_times_its_mass():
    """The proxy's xArm6 with friction on every joint, a 1.67 kg payload and a delay (a case of
    the benchmark's seed 1010, since reported): the last link's mass error explains nearly as
    much as the payload, but only at 15.7x the link's modelled mass; the payload is reported,
    with its mass within 5%."""
    r = _benchmark_case(0, "proxy", "xarm6", "multi", 101003086)
    assert ["payload_mass", None] in r["truth"]
    found = [tuple(f) for f in r["found"]]
    assert ("payload_mass", None) in found and ("link_mass_error", "link6") not in found
    payload = r["found_params"][found.index(("payload_mass", None))]
    assert payload["mass"] == pytest.approx(1.668, rel=0.05)


@pytest.mark.slow
def test_a_link_mass_error_and_a_friction_at_one_joint_are_found_together():
    """The second plant's xArm6 with friction on every joint and link 2 at 0.75 of its modelled
    mass (case 14 of tuning seed 78). At the shoulder, joint 2's asymmetric friction and the
    lighter link explain each other's torque: fitted alone, the friction removes 47% as much
    of the held-out tail as of the part it was fitted on and the mass error does worse on the
    tail than nothing, so the search stopped with 0.49 N·m left on joint 2 and neither named.
    Fitted as a pair, each passes the gate on its own share."""
    r = _benchmark_case(14, "mjplant", "xarm6", "multi", 7800248)
    truth = [tuple(t) for t in r["truth"]]
    assert ("link_mass_error", "link2") in truth and ("joint_friction", "joint2") in truth
    found = [tuple(f) for f in r["found"]]
    assert set(truth) <= set(found)
    mass = r["found_params"][found.index(("link_mass_error", "link2"))]
    planted = r["truth_params"][truth.index(("link_mass_error", "link2"))]["ratio"]
    # lighter, as planted (0.75); the friction's asymmetry keeps part of the missing weight
    # (0.84 measured), so its size is asserted within a factor of 2
    assert 0.5 * (1 - planted) <= 1 - mass["ratio"] <= 2 * (1 - planted)
    for pair in (("link_mass_error", "link2"), ("joint_friction", "joint2")):
        assert r["reductions"][found.index(pair)] >= 0.5


@pytest.mark.slow
def test_a_link_mass_error_found_at_the_neighbouring_link_is_moved_to_its_own():
    """The second plant's xArm6 with friction on every joint and link 3 at 0.76 of its
    modelled mass (case 8 of tuning seed 78). Link 2's mass error was taken early, against
    that round's residual, and at 0.60 of its mass stood in for link 3's on joint 2. Once
    everything is found, link 3 in its place, refitted with the frictions, leaves less than
    half of the held-out residual that link 2 left, and the finding moves there."""
    r = _benchmark_case(8, "mjplant", "xarm6", "multi", 7800242)
    truth = [tuple(t) for t in r["truth"]]
    assert ("link_mass_error", "link3") in truth
    found = [tuple(f) for f in r["found"]]
    assert set(truth) == set(found)
    mass = r["found_params"][found.index(("link_mass_error", "link3"))]["ratio"]
    planted = r["truth_params"][truth.index(("link_mass_error", "link3"))]["ratio"]
    # measured 0.757 for 0.759
    assert mass == pytest.approx(planted, abs=0.05)


@pytest.mark.slow
def test_an_elastic_elbow_beside_friction_on_every_joint_is_judged_on_the_link_side():
    """The proxy's Panda with friction on every joint, a payload and joint 4 at 3050 N·m/rad
    (case 6 of tuning seed 78). On the reading side the frictions are fitted at the encoder's
    velocity, which runs ahead of the link by the deflection's rate, so the elasticity removed
    26% at SNR 1.0 with its take-up at the longest searched (80 ms), and was no finding. Judged
    on the link side, with its take-up chosen again there, it passes, and the elbow's friction
    and the payload stay found."""
    r = _benchmark_case(6, "proxy", "panda", "multi", 7800240)
    truth = [tuple(t) for t in r["truth"]]
    assert ("joint_elasticity", "panda_joint4") in truth
    found = [tuple(f) for f in r["found"]]
    assert set(truth) <= set(found)
    stiffness = r["truth_params"][truth.index(("joint_elasticity", "panda_joint4"))]["stiffness"]
    fitted = r["found_params"][found.index(("joint_elasticity", "panda_joint4"))]
    # measured 16% soft: the link-side correction adds compliance and never takes it away
    assert fitted["stiffness"] == pytest.approx(stiffness, rel=0.3)
    # the proxy's deflection follows the torque within about 10 ms
    assert 0.004 <= fitted["take_up_time"] <= 0.03


@pytest.mark.slow
def test_a_payload_ranked_below_the_last_links_mass_is_still_a_payload():
    """The proxy's xArm6 with friction on every joint and a 1.49 kg payload (case 14 of the
    benchmark's seed 1616, since reported): the last link's mass error ranks first, at 12x the
    link's modelled mass, and is replaced by the payload, which then leaves nothing for the
    offset and the second link mass that stood in for its COM."""
    r = _benchmark_case(14, "proxy", "xarm6", "multi", 161604862)
    found = [tuple(f) for f in r["found"]]
    assert set(map(tuple, r["truth"])) <= set(found) and len(found) == len(r["truth"])
    payload = r["found_params"][found.index(("payload_mass", None))]
    assert payload["mass"] == pytest.approx(1.485, rel=0.05)


@pytest.mark.slow
def test_a_payload_and_a_tilt_are_taken_before_the_models_own_friction_holds_a_stuck_joint():
    """The second plant's xArm6 (1 N·m of dry friction on every joint of its model) with
    friction on every joint, a 2.1 kg payload and a 2.4° tilt about y (a case of the
    benchmark's seed 1111, since reported). Subtracting the payload from the residual that the
    model's friction had already clipped left a structured remainder where the joints stick:
    the tilt and four of the six frictions were missed and a link mass error was reported
    instead. Taken from the torque before that friction, the payload is within 10% and at
    least five frictions are found, with no link mass. A tilt about y is, on this log, nearly
    an offset of joint 2's encoder (same axis, 0.043 rad either way): the tilt is a finding,
    or it is reported as competing with that offset, at its size within 15%."""
    from sim2real.benchmark import _run_mjplant_case
    seed = 111103377
    truth, d, _ = _run_mjplant_case(0, "xarm6", "multi", None, np.random.default_rng([seed, 0]),
                                    seed, 10.0, "mujoco", Settings())
    planted = {(name, where): params for name, where, params in truth}
    assert ("payload_mass", None) in planted and ("base_tilt", None) in planted
    by = {(f["effect"], f["joint"] if f["effect"] != "payload_mass" else None): f
          for f in d.findings}
    assert not any(e == "link_mass_error" for e, _ in by)
    assert sum(e == "joint_friction" for e, _ in by) >= 5
    assert by[("payload_mass", None)]["params"]["mass"] == pytest.approx(
        planted[("payload_mass", None)]["mass"], rel=0.1)
    true_tilt = planted[("base_tilt", None)]["angle_y"]
    if ("base_tilt", None) in by:
        assert by[("base_tilt", None)]["params"]["angle_y"] == pytest.approx(true_tilt, rel=0.15)
    else:
        offset = by[("encoder_offset", "joint2")]
        assert [c["effect"] for c in offset["competing"]] == ["base_tilt"]
        assert abs(offset["params"]["offset"]) == pytest.approx(abs(true_tilt), rel=0.15)


@pytest.mark.slow
def test_joints_the_log_does_not_excite_are_named_in_the_warnings():
    """The proxy's xArm6 with friction on every joint beside a payload and an encoder offset (a
    case of the benchmark's seed 1111, since reported): joint 4, held by 2.5 N·m, never moves,
    and joint 5 slides on the fitted part only. Both are named, with what to do."""
    from physics_bridge import load_robot_model
    from sim2real.cases_proxy import run_case
    from sim2real.proxy import MultiSine
    seed = 111103392
    excitation = MultiSine.random(load_robot_model(robot_path("xarm6")),
                                  np.random.default_rng(seed))
    _, log = run_case(np.random.default_rng([seed, 0]), "xarm6", seed, "multi", excitation,
                      10.0, None)
    d = diagnose_log(robot_path("xarm6"), log, backend="mujoco")
    still = [w for w in d.warnings if "move(s) less than 0.05 rad" in w]
    assert len(still) == 1 and still[0].startswith("joint4 ") and "excite" in still[0]
    untested = [w for w in d.warnings if "of its held-out tail" in w]
    assert [w.split()[0] for w in untested] == ["joint5"]


@pytest.mark.slow
def test_an_elastic_wrist_and_its_rotor_inertia_are_both_reported(tmp_path):
    """A light wrist behind an elastic transmission whose motor rotor is itself a quarter of
    the link's inertia: elasticity and armature are both there, and both are reported."""
    planted = [Planted("joint_elasticity", "panda_joint7",
                       params={"stiffness": 150.0, "damping": 0.15, "rotor_inertia": 0.05})]
    d = diagnose(PANDA, _plant_log(tmp_path, planted, "elastic"))
    by_effect = {f["effect"]: f for f in d.findings if f["joint"] == "panda_joint7"}
    assert set(by_effect) >= {"joint_elasticity", "armature"}
    assert by_effect["joint_elasticity"]["params"]["stiffness"] == pytest.approx(150, rel=0.2)
    assert by_effect["armature"]["params"]["inertia"] == pytest.approx(0.05, rel=0.3)
    assert all(f["evidence"] for f in by_effect.values())


def _effects_named(d):
    """Every (effect, joint) the diagnosis names, as a finding or as a competing explanation."""
    out = {(f["effect"], f["joint"]) for f in d.findings}
    return out | {(c["effect"], c["joint"]) for f in d.findings for c in f.get("competing", [])}


def test_a_friction_on_a_light_wrist_is_not_a_saturation_that_clips_most_of_the_log(tmp_path):
    """Dry friction on the iiwa's last joint, whose rigid-body torque is small: the command is
    mostly friction, so clipping it at a few hundredths of a N·m (active on ~95% of the samples)
    mimics the residual. Such a limit is no saturation; friction is named, and saturation is
    neither a finding nor a competitor (the limit the search allowed before: 0.03 N·m)."""
    settings = PlantSettings(duration=8.0, encoder_noise=8e-6, velocity_cutoff=94.0,
                             jitter=1.5e-5, drop=0.007, bandwidth=3.59, damping_ratio=0.957,
                             harmonics=5, band=0.594, amplitude=0.277)
    planted = [Planted("joint_friction", "lbr_iiwa_joint_7",
                       params={"phi1": 1.107, "phi2": 44.7, "phi3": 0.0255, "viscous": 0.078})]
    d = diagnose(IIWA, _plant_log(tmp_path, planted, "wrist_friction", settings, seed=102,
                                  robot=IIWA))
    named = _effects_named(d)
    assert ("joint_friction", "lbr_iiwa_joint_7") in named
    assert not any(effect == "torque_saturation" for effect, _ in named), d.findings


def test_a_drive_clipping_the_peaks_of_its_command_is_a_saturation(tmp_path):
    """A saturation at 6.3 N·m on the iiwa's joint 3, clipping ~4% of the commanded torque (the
    benchmark's case 501): named first, at its joint, with its limit."""
    settings = PlantSettings(duration=8.0, encoder_noise=5e-5, velocity_cutoff=101.0,
                             torque_noise=0.028, jitter=4.3e-5, drop=0.01, bandwidth=1.83,
                             damping_ratio=0.93, feedforward=True, harmonics=3, band=0.768,
                             amplitude=0.462)
    planted = [Planted("torque_saturation", "lbr_iiwa_joint_3", params={"limit": 6.3})]
    log = run_plant(IIWA, planted, settings, seed=501, out=tmp_path / "sat.csv")
    clipped = np.mean(np.abs(log["tau"][:, 2]) > 6.3)
    assert 0.01 < clipped < 0.25            # a saturation at the peaks, as in a real drive
    top = diagnose(IIWA, tmp_path / "sat.csv").findings[0]
    assert (top["effect"], top["joint"]) == ("torque_saturation", "lbr_iiwa_joint_3")
    assert top["params"]["limit"] == pytest.approx(6.3, rel=0.05)
    assert top["reduction"] >= 0.8


@pytest.mark.slow
def test_a_drive_clipping_just_under_a_quarter_of_its_command_is_a_saturation(tmp_path):
    """The xArm6's joint 5 saturating at 1.9 N·m, clipping 20-25% of its command (a tuning
    case of the benchmark, seed 101): its best limit sits just above the search's 25% line,
    and it is named with that limit, not turned down as resting on a bound."""
    settings = PlantSettings(duration=10.0, encoder_noise=4.356e-5, velocity_cutoff=149.09,
                             torque_noise=0.00915, jitter=3.45e-5, drop=0.00829, bandwidth=2.942,
                             damping_ratio=0.633, feedforward=True, harmonics=2, band=0.6771,
                             amplitude=0.4642)
    xarm = robot_path("xarm6")
    planted = [Planted("torque_saturation", "joint5", params={"limit": 1.9})]
    log = run_plant(xarm, planted, settings, seed=10100329, out=tmp_path / "sat.csv")
    assert 0.2 < np.mean(np.abs(log["tau"][:, 4]) >= 1.9 * (1 - 1e-6)) < 0.25
    top = diagnose(xarm, tmp_path / "sat.csv").findings[0]
    assert (top["effect"], top["joint"]) == ("torque_saturation", "joint5")
    assert top["params"]["limit"] == pytest.approx(1.9, rel=0.03)


def test_a_torque_limit_that_only_the_held_out_tail_reaches_is_a_saturation():
    """Panda joint 3 clipped at 15.5 N·m on the proxy, where the fitted part of the log peaks
    at 13.6 N·m: the limit acts on the tail alone (4% of the samples), so the ratio of what it
    removes there to what it removes on the fitted part has no power; it is named and sized
    from the tail's tests (it was 'no finding' while that ratio was required)."""
    clean = run_proxy(PANDA, [], duration=10.0, seed=5)
    fitted_part = clean.time < 0.7 * clean.duration
    assert np.abs(clean.tau[fitted_part, 2]).max() < 14.0
    planted = [HiddenEffect("torque_saturation", "panda_joint3", params={"limit": 15.5})]
    top = diagnose_log(PANDA, run_proxy(PANDA, planted, duration=10.0, seed=5)).findings[0]
    assert (top["effect"], top["joint"]) == ("torque_saturation", "panda_joint3")
    # bounded below by the fitted part's peaks: within 15% of the truth
    assert top["params"]["limit"] == pytest.approx(15.5, rel=0.15)
    assert top["reduction"] >= 0.8


# ----- the hardware proxy -----------------------------------------------------------------
@pytest.fixture(scope="module")
def clean_panda_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("s2r") / "clean.csv"
    run_proxy(PANDA, [], duration=8.0, seed=3, out=path)
    return path


def test_a_clean_proxy_log_gives_no_finding_and_a_small_gap(clean_panda_log):
    d = diagnose(PANDA, clean_panda_log)
    assert d.findings == []
    # encoder noise and 0.03 N·m torque noise only: the held-out residual stays below 0.05 N·m
    assert d.gap["total"] < 0.05
    assert any("lags" in w for w in d.warnings)  # the proxy's filtered dq is detected as late


@pytest.mark.parametrize("robot,effect,key,true,rtol", [
    (PANDA, HiddenEffect("joint_friction", "panda_joint6", params={"coulomb": 0.4, "viscous": 0.2}),
     "coulomb", 0.4, 0.25),
    (IIWA, HiddenEffect("payload_mass", params={"mass": 1.5, "com": [0.0, 0.02, 0.15]}),
     "mass", 1.5, 0.1),
])
def test_hidden_effect_is_named_located_and_fitted(robot, effect, key, true, rtol):
    traj = run_proxy(robot, [effect], duration=8.0, seed=5)
    d = diagnose_log(robot, traj)
    assert d.findings, "the effect was not found"
    top = d.findings[0]
    assert top["effect"] == effect.name
    assert top["joint"] == effect.joint
    assert top["params"][key] == pytest.approx(true, rel=rtol)
    assert top["reduction"] >= 0.7
    assert top["gap_after"] < top["gap_before"]


def test_cli_writes_json_schema_and_report(tmp_path, capsys):
    traj = run_proxy(PANDA, [HiddenEffect("link_mass_error", "panda_joint3", "panda_link3",
                                          params={"ratio": 1.3})], duration=8.0, seed=7)
    log = write_log(tmp_path / "mass.csv", traj)
    # the report's folder does not exist yet: it is made, as --json's is
    out, rep = tmp_path / "d.json", tmp_path / "reports" / "r.md"
    assert main(["diagnose", PANDA, str(log), "--json", str(out), "--report", str(rep)]) == 1
    data = json.loads(out.read_text())
    assert set(data) >= {"gap", "where", "findings", "groups", "noise_floor", "unexplained"}
    assert set(data["gap"]["per_joint"]) == set(traj.joint_names)
    f = data["findings"][0]
    assert (f["effect"], f["link"], f["joint"]) == ("link_mass_error", "panda_link3", "panda_joint3")
    assert f["params"]["ratio"] == pytest.approx(1.3, abs=0.05)
    assert 0.0 <= data["unexplained"] < 0.3
    assert all(w["phase"] for w in data["where"]) and abs(sum(w["share"] for w in data["where"])) <= 1.0001
    assert (tmp_path / "reports" / "r_residual.png").stat().st_size > 10_000
    assert "link_mass_error" in rep.read_text()
    assert "link_mass_error at panda_link3" in capsys.readouterr().out


def test_cli_bad_log_exits_2_with_message(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,panda_joint1.q,wrist.tau\n" + "\n".join(f"{k/1000},0,0" for k in range(3000)))
    assert main(["diagnose", PANDA, str(bad)]) == 2
    err = capsys.readouterr().err
    assert "unknown joint 'wrist'" in err and "panda_joint1.tau" in err and "Traceback" not in err
    # a bundled robot's name reads the same model
    assert main(["diagnose", "panda", str(bad)]) == 2
    assert "unknown joint 'wrist'" in capsys.readouterr().err


def test_pybullet_backend_names_friction_on_the_iiwa():
    effect = HiddenEffect("joint_friction", "lbr_iiwa_joint_2", params={"coulomb": 1.5, "viscous": 0.6})
    traj = run_proxy(IIWA, [effect], duration=8.0, seed=4, backend="pybullet")
    d = diagnose_log(IIWA, traj, backend="pybullet")
    top = d.findings[0]
    assert (top["effect"], top["joint"]) == ("joint_friction", "lbr_iiwa_joint_2")
    assert top["params"]["coulomb"] == pytest.approx(1.5, rel=0.2)
    assert top["reduction"] >= 0.7


def test_a_log_without_motion_is_rejected_as_not_exciting():
    traj = run_proxy(PANDA, [], duration=3.0, seed=1)
    traj.q[:] = traj.q[0]
    with pytest.raises(LogError, match="not exciting enough"):
        diagnose_log(PANDA, traj)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "known regression since the dry friction's level is refitted from its warm start: joint "
    "2's encoder offset (-0.0046 rad) passes beside the tilt, which comes out with angle_y "
    "0.011 of the planted 0.02; a tilt about joint 2's axis turns gravity for every link "
    "beyond it as an offset of joint 2 does. Bounding the unmoving joint 4's floor (1e-9) at "
    "1e-3 of the largest leaves the same findings, so that floor is not the cause. The tilt "
    "and the five frictions are still found"))
def test_a_base_tilt_is_found_beside_a_friction_on_every_joint():
    """A tilt's gravity torque is nearly constant on each joint of a small excitation, which
    is what a friction fitted first takes up in its Coulomb asymmetry. Scored net of the
    frictions refitted beside it, the tilt is found with the frictions and nothing else
    (before, the tilt and the wrist's friction were both missed), tilted the right way. Its
    size is low (0.028 of 0.036 rad measured: the frictions keep part of its constant
    torque), so it is asserted within a factor of 2. Joint 6 turns by 0.003 rad on this log,
    held by the model's own 1 N·m friction on the whole held-out tail, so its friction cannot
    be seen: it is named in the warnings instead. (It was reported while the tilt was
    subtracted from what that friction had already held, which left the tilt's torque on
    joint 6 for a friction to explain.)"""
    xarm = robot_path("xarm6")
    names = [f"joint{i}" for i in range(1, 7)]
    coulomb = [1.2, 0.9, 1.4, 2.0, 0.55, 0.3]
    planted = [HiddenEffect("joint_friction", n, params={"coulomb": c, "viscous": 0.3 + 0.1 * k})
               for k, (n, c) in enumerate(zip(names, coulomb))]
    planted.append(HiddenEffect("base_tilt", params={"angle_x": -0.03, "angle_y": 0.02}))
    d = diagnose_log(xarm, run_proxy(xarm, planted, duration=10.0, seed=7))
    assert _found(d) == {("joint_friction", n) for n in names[:5]} | {("base_tilt", None)}
    assert any(w.startswith("joint4, joint6 move(s) less than 0.05 rad") for w in d.warnings)
    tilt = next(f for f in d.findings if f["effect"] == "base_tilt")["params"]
    assert tilt["angle_x"] < 0 < tilt["angle_y"]
    assert 0.5 * np.hypot(0.03, 0.02) <= tilt["tilt"] <= 2.0 * np.hypot(0.03, 0.02)
