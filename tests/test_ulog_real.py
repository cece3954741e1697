"""The ULog reader on real PX4 logs of several firmware generations."""
from __future__ import annotations

import numpy as np
import pytest
from pyulog import ULog

import flightlab

# file: (duration of the state streams [s], vehicle type, is quadrotor, firmware,
#        flight modes in order, streams that must exist, PWM instance chosen)
CASES = {
    "sample.ulg": (68.92, "quadrotor", True, "git fd483321", ["MANUAL"],
                   {"position", "attitude", "rates", "controls", "pwm", "status"}, 0),
    "sample_appended_multiple.ulg": (9.61, "quadrotor", True, "git f54a6c29", ["MANUAL"],
                                     {"position", "attitude", "rates", "controls", "pwm"}, 0),
    "sample_log_small.ulg": (6.50, "VTOL standard (quadrotor + fixed wing)", False, "git 8583f1da",
                             ["MANUAL"], {"position", "attitude", "rates", "pwm"}, 0),
    "sample_px4_events.ulg": (31.10, "quadrotor", True, "git cb09dde6",
                              ["AUTO_LOITER", "AUTO_TAKEOFF", "AUTO_LOITER", "AUTO_RTL", "AUTO_LOITER"],
                              {"position", "attitude", "rates", "reference", "motors", "pwm",
                               "thrust_setpoint", "torque_setpoint"}, 0),
    "battery_brownout.ulg": (76.00, "quadrotor", True, "v1.15.1", ["POSCTL"],
                             {"position", "attitude", "rates", "reference", "motors", "pwm",
                              "thrust_setpoint", "torque_setpoint"}, 0),
    "motor_failure.ulg": (39.58, "quadrotor", True, "v1.9.0 (beta)", ["AUTO_MISSION", "AUTO_RTL"],
                          {"position", "attitude", "rates", "reference", "controls", "pwm"}, 2),
    "quadrotor_local.ulg": (92.46, "quadrotor", True, "v1.16.1 (RC)", ["STAB"],
                            {"position", "attitude", "rates", "motors", "pwm"}, 0),
}


@pytest.fixture(scope="module")
def flights(real_logs):
    return {name: flightlab.load(real_logs / "ulog" / name) for name in CASES}


def test_every_real_ulog_is_covered(real_logs):
    assert {p.name for p in (real_logs / "ulog").glob("*.ulg")} == set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_pinned_facts(flights, real_logs, name):
    duration, vtype, is_quad, firmware, modes, streams, instance = CASES[name]
    flight = flights[name]
    m = flight.meta
    assert m.duration_s == pytest.approx(duration, abs=0.01)
    assert m.vehicle_type == vtype
    assert m.is_quadrotor is is_quad
    assert m.firmware == firmware
    assert [s.name for s in m.modes] == modes
    assert streams <= set(flight.streams)
    assert m.output_instance == instance
    # duration within 1 s of the true span of the state streams, measured with pyulog directly
    ulog = ULog(str(real_logs / "ulog" / name), ["vehicle_local_position", "vehicle_attitude"])
    stamps = np.concatenate([d.data["timestamp"] for d in ulog.data_list])
    assert abs(m.duration_s - (stamps.max() - stamps.min()) / 1e6) < 1.0


def test_stale_last_timestamp_does_not_set_duration(flights, real_logs):
    ulog = ULog(str(real_logs / "ulog" / "sample_log_small.ulg"))  # every topic, incl. the stale one
    assert (ulog.last_timestamp - ulog.start_timestamp) / 1e6 > 1000
    assert flights["sample_log_small.ulg"].meta.duration_s < 7


def test_vtol_is_flagged(flights):
    assert any(w.startswith("not a multicopter") for w in flights["sample_log_small.ulg"].meta.warnings)


def test_xy_valid_warning(flights):
    warnings = flights["quadrotor_local.ulg"].meta.warnings
    assert any("xy_valid = 0) for 100%" in w for w in warnings)
    assert not any("xy_valid" in w for w in flights["battery_brownout.ulg"].meta.warnings)


def test_dropouts(flights):
    m = flights["sample.ulg"].meta
    assert m.dropouts == 4
    assert m.dropout_ms == pytest.approx(119, abs=1)


def test_pwm_instance_choice_says_why(flights):
    choice = flights["motor_failure.ulg"].meta.output_choice
    assert "instance 2 of 3" in choice and "0-6158, not PWM" in choice and "all zero" in choice
    assert "PWM_MAIN_FUNC1,2,3,4 = motors 1-4" in flights["battery_brownout.ulg"].meta.output_choice
    pwm = flights["battery_brownout.ulg"].streams["pwm"]
    assert pwm[["pwm_1", "pwm_2", "pwm_3", "pwm_4"]].to_numpy().max() == pytest.approx(1684)


def test_old_and_new_setpoint_generations(flights):
    old = flights["motor_failure.ulg"]  # trajectory_setpoint.x/y/z (v1.9)
    new = flights["sample_px4_events.ulg"]  # trajectory_setpoint.position[3]
    for flight in (old, new):
        assert flight.meta.reference_segments
        assert np.isfinite(flight.streams["reference"]["z_ref"]).any()
    assert new.meta.reference_segments[0][0] == pytest.approx(9.8, abs=0.1)


def test_rates_from_both_generations(flights):
    for name in ("sample.ulg", "sample_px4_events.ulg"):
        rates = flights[name].streams["rates"]
        assert np.isfinite(rates[["p", "q", "r"]].to_numpy()).all()


def test_aligned_table_has_core_columns(flights):
    table = flights["battery_brownout.ulg"].table()
    assert tuple(table.columns[:1]) == ("t",)
    assert set(flightlab.flight.CORE_COLUMNS) <= set(table.columns)
    assert np.allclose(np.diff(table["t"]), 0.01)
    assert table["t"].iloc[-1] == pytest.approx(76.0, abs=0.01)
    assert np.isfinite(table["x"]).all()
    # attitude starts 19 ms after position: NaN before its first sample, never after
    first = flights["battery_brownout.ulg"].streams["attitude"]["t"].iloc[0]
    assert np.isfinite(table.loc[table.t >= first, "yaw"]).all()
    assert table.loc[table.t < first, "yaw"].isna().all()


def test_gzip_loads_the_same(real_logs, tmp_path):
    import gzip

    src = real_logs / "ulog" / "sample_log_small.ulg"
    gz = tmp_path / "small.ulg.gz"
    gz.write_bytes(gzip.compress(src.read_bytes()))
    a, b = flightlab.load(src), flightlab.load(gz)
    assert a.meta.sha256 == b.meta.sha256
    assert a.table().equals(b.table())
