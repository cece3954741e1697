"""The time-series sections of the flight page, as data (:mod:`.series` draws them).

Each lists the fields of every PX4 generation that holds its data; the ones a log lacks are
left out. Angles are drawn in degrees, everything else in the topic's own unit unless the
panel says otherwise.
"""
from __future__ import annotations

import numpy as np

from flightlab.report.flight_sections.series import Series, SeriesPanel, SeriesSection

DEG = 180.0 / np.pi
AXES = ("x", "y", "z")


def _xyz(topic: str, base: str, label: str, scale: float = 1.0) -> tuple[Series, ...]:
    return tuple(Series(topic, f"{base}[{i}]", f"{label} {a}".strip(), scale) for i, a in enumerate(AXES))


def _channels(topic: str, base: str, label: str, count: int, instance: int = 0, first: int = 1) -> tuple[Series, ...]:
    return tuple(Series(topic, f"{base}[{i}]", f"{label} {i + first}", instance=instance, varying=True)
                 for i in range(count))


ALTITUDE = SeriesSection(
    "altitude", "Altitude estimate", "GPS altitude above mean sea level, barometric altitude and the fused "
    "altitude estimate (vehicle_gps_position, vehicle_air_data, vehicle_global_position).",
    "No altitude data in this log (vehicle_gps_position, vehicle_air_data, vehicle_global_position).",
    (SeriesPanel("altitude [m]", (Series("vehicle_gps_position", "alt", "GPS altitude (MSL)", 1e-3),
                                  Series("vehicle_gps_position", "altitude_msl_m", "GPS altitude (MSL)"),
                                  Series("vehicle_air_data", "baro_alt_meter", "barometer altitude"),
                                  Series("sensor_combined", "baro_alt_meter", "barometer altitude"),
                                  Series("vehicle_global_position", "alt", "fused altitude"),
                                  Series("position_setpoint_triplet", "current.alt", "altitude setpoint"))),), 220)

RATE_INTEGRAL = SeriesSection(
    "rate-integral", "Rate controller integrals", "The integral terms of the roll, pitch and yaw rate controllers "
    "(rate_ctrl_status; PX4 limits them with MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM).",
    "No rate-controller state in this log (rate_ctrl_status).",
    (SeriesPanel("integral [-]", (Series("rate_ctrl_status", "rollspeed_integ", "roll"),
                                  Series("rate_ctrl_status", "pitchspeed_integ", "pitch"),
                                  Series("rate_ctrl_status", "yawspeed_integ", "yaw"))),), 190)

VELOCITY = SeriesSection(
    "velocity", "Velocity", "Estimated velocity and its setpoint per axis, NED (vehicle_local_position, "
    "vehicle_local_position_setpoint).", "No velocity estimate in this log (vehicle_local_position).",
    tuple(SeriesPanel(f"v{a} (NED) [m/s]", (Series("vehicle_local_position", f"v{a}", "estimated"),
                                            Series("vehicle_local_position_setpoint", f"v{a}", "setpoint")))
          for a in AXES))

VISUAL_ODOMETRY = SeriesSection(
    "visual-odometry", "Visual odometry", "Position and velocity from an external vision system, NED "
    "(vehicle_visual_odometry).", "No visual odometry in this log (vehicle_visual_odometry).",
    (SeriesPanel("position [m]", tuple(Series("vehicle_visual_odometry", a, a) for a in AXES)
                 + _xyz("vehicle_visual_odometry", "position", "")),
     SeriesPanel("velocity [m/s]", tuple(Series("vehicle_visual_odometry", f"v{a}", f"v{a}") for a in AXES)
                 + _xyz("vehicle_visual_odometry", "velocity", "v"))))

AIRSPEED = SeriesSection(
    "airspeed", "Airspeed", "True and indicated airspeed, and the ground speed from GPS (airspeed_validated, "
    "airspeed, vehicle_gps_position).", "No airspeed in this log (airspeed_validated, airspeed).",
    (SeriesPanel("speed [m/s]", (Series("airspeed_validated", "true_airspeed_m_s", "true airspeed"),
                                 Series("airspeed_validated", "indicated_airspeed_m_s", "indicated airspeed"),
                                 Series("airspeed", "true_airspeed_m_s", "true airspeed (sensor)"),
                                 Series("airspeed", "indicated_airspeed_m_s", "indicated airspeed (sensor)"),
                                 Series("airspeed_validated", "true_ground_minus_wind_m_s", "ground minus wind"))),),
    200)

TECS = SeriesSection(
    "tecs", "TECS", "The fixed-wing energy controller's height rate and its setpoint (tecs_status).",
    "No fixed-wing energy controller in this log (tecs_status).",
    (SeriesPanel("height rate [m/s]", (Series("tecs_status", "height_rate", "height rate"),
                                       Series("tecs_status", "height_rate_setpoint", "setpoint"))),))

MANUAL_CONTROL = SeriesSection(
    "rc", "Manual control inputs", "Sticks and switches of the radio or joystick, normalised "
    "(manual_control_setpoint, manual_control_switches), and the raw RC channels (input_rc [us], rc_channels).",
    "No radio or joystick input in this log (manual_control_setpoint, input_rc, rc_channels).",
    (SeriesPanel("sticks [-1..1]", (Series("manual_control_setpoint", "roll", "roll"),
                                    Series("manual_control_setpoint", "y", "roll"),
                                    Series("manual_control_setpoint", "pitch", "pitch"),
                                    Series("manual_control_setpoint", "x", "pitch"),
                                    Series("manual_control_setpoint", "yaw", "yaw"),
                                    Series("manual_control_setpoint", "r", "yaw"),
                                    Series("manual_control_setpoint", "throttle", "throttle"),
                                    Series("manual_control_setpoint", "z", "throttle"),
                                    Series("manual_control_setpoint", "aux1", "aux 1", varying=True),
                                    Series("manual_control_setpoint", "aux2", "aux 2", varying=True))),
     SeriesPanel("switches", (Series("manual_control_switches", "mode_slot", "mode slot"),
                              Series("manual_control_switches", "kill_switch", "kill switch")), "step"),
     SeriesPanel("raw RC [us]", _channels("input_rc", "values", "channel", 18)),
     SeriesPanel("RC channels [-1..1]", _channels("rc_channels", "channels", "rc channel", 18))))

CONTROLS_1 = SeriesSection(
    "controls-1", "Actuator controls 1 (VTOL in fixed-wing mode)", "Fixed-wing torque and thrust demands of a "
    "VTOL (actuator_controls_1).", "No second actuator-control group in this log (actuator_controls_1).",
    (SeriesPanel("control [-1..1]", (Series("actuator_controls_1", "control[0]", "roll"),
                                     Series("actuator_controls_1", "control[1]", "pitch"),
                                     Series("actuator_controls_1", "control[2]", "yaw"),
                                     Series("actuator_controls_1", "control[3]", "thrust"))),))

ACTUATOR_OUTPUTS = SeriesSection(
    "outputs", "Actuator outputs", "Normalised motor and servo commands (actuator_motors, actuator_servos) and "
    "every output group's values (actuator_outputs instances 0-2: main, AUX, extra); constant channels are left out.",
    "No actuator outputs in this log (actuator_motors, actuator_servos, actuator_outputs).",
    (SeriesPanel("motors [0..1]", _channels("actuator_motors", "control", "motor", 12)),
     SeriesPanel("servos [-1..1]", _channels("actuator_servos", "control", "servo", 8)),
     SeriesPanel("main outputs", _channels("actuator_outputs", "output", "main", 16, 0, 0)),
     SeriesPanel("AUX outputs", _channels("actuator_outputs", "output", "AUX", 16, 1, 0)),
     SeriesPanel("extra outputs", _channels("actuator_outputs", "output", "extra", 16, 2, 0))))

ESC_RPM = SeriesSection(
    "esc-rpm", "Motor RPM", "Motor speed reported by each ESC (esc_status).",
    "No ESC telemetry in this log (esc_status).",
    (SeriesPanel("speed [rpm]", tuple(Series("esc_status", f"esc[{i}].esc_rpm", f"ESC {i + 1}", varying=True)
                                      for i in range(8))),), 200)

RAW_ACCEL = SeriesSection(
    "raw-accel", "Raw acceleration", "Accelerometer, body FRD axes (sensor_combined).",
    "No accelerometer data in this log (sensor_combined).",
    (SeriesPanel("acceleration [m/s²]", _xyz("sensor_combined", "accelerometer_m_s2", "")),), 220)

RAW_GYRO = SeriesSection(
    "raw-gyro", "Raw angular speed (gyroscope)", "Gyroscope, body FRD axes (sensor_combined).",
    "No gyroscope data in this log (sensor_combined).",
    (SeriesPanel("angular speed [deg/s]", _xyz("sensor_combined", "gyro_rad", "", DEG)),), 220)

VIBRATION_METRICS = SeriesSection(
    "vibration-metrics", "Vibration metrics", "Per IMU: the accelerometer vibration metric (above 30 m/s² "
    "the estimate suffers), the gyroscope vibration metric and the coning metric (vehicle_imu_status).",
    "No vibration metrics in this log (vehicle_imu_status).",
    (SeriesPanel("accel vibration [m/s²]", tuple(Series("vehicle_imu_status", "accel_vibration_metric", f"IMU {i}",
                                                        instance=i) for i in range(4))),
     SeriesPanel("gyro vibration [rad/s]", tuple(Series("vehicle_imu_status", "gyro_vibration_metric", f"IMU {i}",
                                                        instance=i) for i in range(4))),
     SeriesPanel("coning [rad²]", tuple(Series("vehicle_imu_status", f, f"IMU {i}", instance=i) for i in range(4)
                                        for f in ("delta_angle_coning_metric", "gyro_coning_vibration")))))

MAGNETOMETER = SeriesSection(
    "magnetometer", "Raw magnetic field strength", "Magnetometer, body FRD axes (vehicle_magnetometer, or "
    "sensor_combined in older logs).", "No magnetometer data in this log (vehicle_magnetometer, sensor_combined).",
    (SeriesPanel("field [gauss]", _xyz("vehicle_magnetometer", "magnetometer_ga", "")
                 + _xyz("sensor_combined", "magnetometer_ga", "")),), 200)

DISTANCE = SeriesSection(
    "distance", "Distance sensor", "Measured distance and its variance (distance_sensor), and the estimated "
    "distance to the ground with its validity (vehicle_local_position).",
    "No distance sensor in this log (distance_sensor).",
    (SeriesPanel("distance [m]", (Series("distance_sensor", "current_distance", "distance"),
                                  Series("distance_sensor", "variance", "variance [m²]"),
                                  Series("distance_sensor", "covariance", "variance [m²]"),
                                  Series("vehicle_local_position", "dist_bottom", "estimated distance to ground"),
                                  Series("vehicle_local_position", "dist_bottom_valid", "valid"))),), 200)

GPS_UNCERTAINTY = SeriesSection(
    "gps-uncertainty", "GPS uncertainty", "The receiver's position and speed accuracy, dilution of precision, "
    "satellites used and fix type (vehicle_gps_position; fix 3: 3-D, 4: DGPS, 5: RTK float, 6: RTK fixed).",
    "No GPS receiver in this log (vehicle_gps_position).",
    (SeriesPanel("accuracy [m]", (Series("vehicle_gps_position", "eph", "horizontal accuracy"),
                                  Series("vehicle_gps_position", "epv", "vertical accuracy"))),
     SeriesPanel("dilution of precision", (Series("vehicle_gps_position", "hdop", "HDOP"),
                                           Series("vehicle_gps_position", "vdop", "VDOP"))),
     SeriesPanel("speed accuracy [m/s]", (Series("vehicle_gps_position", "s_variance_m_s", "speed accuracy"),)),
     SeriesPanel("satellites, fix", (Series("vehicle_gps_position", "satellites_used", "satellites used"),
                                     Series("vehicle_gps_position", "fix_type", "fix type")), "step")))

GPS_NOISE = SeriesSection(
    "gps-noise", "GPS noise and jamming", "The receiver's noise level and jamming indicator, and its jamming and "
    "spoofing states where it reports them (vehicle_gps_position; states 0: unknown, 1: OK, 2: warning, "
    "3: critical / detected).", "No GPS receiver in this log (vehicle_gps_position).",
    (SeriesPanel("noise per ms", (Series("vehicle_gps_position", "noise_per_ms", "noise per ms"),)),
     SeriesPanel("jamming indicator", (Series("vehicle_gps_position", "jamming_indicator", "jamming indicator"),)),
     SeriesPanel("state", (Series("vehicle_gps_position", "jamming_state", "jamming state"),
                           Series("vehicle_gps_position", "spoofing_state", "spoofing state")), "step")))

THRUST_AND_MAG = SeriesSection(
    "thrust-mag", "Thrust and magnetic field", "The norm of the magnetic field against the thrust demand: a "
    "field that follows the thrust shows interference from the motor currents (vehicle_magnetometer, "
    "vehicle_thrust_setpoint or actuator_controls_0).",
    "No magnetometer data in this log (vehicle_magnetometer, sensor_combined).",
    (SeriesPanel("field norm [gauss]", tuple(Series(topic, tuple(f"magnetometer_ga[{i}]" for i in range(3)),
                                                    "field norm")
                                             for topic in ("vehicle_magnetometer", "sensor_combined"))),
     SeriesPanel("thrust [0..1]", (Series("vehicle_thrust_setpoint", tuple(f"xyz[{i}]" for i in range(3)), "thrust"),
                                   Series("actuator_controls_0", "control[3]", "thrust")))))

POWER = SeriesSection(
    "power", "Power", "Battery voltage, current, charge drawn and remaining, the battery model's open-circuit "
    "voltage and internal resistance where logged (battery_status), and the board's 5 V and 3.3 V rails "
    "(system_power).", "No power data in this log (battery_status, system_power).",
    (SeriesPanel("voltage [V]", (Series("battery_status", "voltage_v", "battery"),
                                 Series("battery_status", "ocv_estimate", "open-circuit estimate"),
                                 Series("system_power", "voltage5v_v", "5 V rail", varying=True),
                                 Series("system_power", "voltage5V_v", "5 V rail", varying=True),
                                 Series("system_power", "sensors3v3[0]", "3.3 V rail", varying=True),
                                 Series("system_power", "voltage3v3_v", "3.3 V rail", varying=True))),
     SeriesPanel("current [A]", (Series("battery_status", "current_a", "current"),)),
     SeriesPanel("discharged [mAh]", (Series("battery_status", "discharged_mah", "discharged"),)),
     SeriesPanel("remaining [0..1]", (Series("battery_status", "remaining", "remaining"),)),
     SeriesPanel("resistance [mΩ]", (Series("battery_status", "internal_resistance_estimate",
                                            "internal resistance estimate", 1e3),))))

TEMPERATURE = SeriesSection(
    "temperature", "Temperature", "Barometer, accelerometer, airspeed sensor, battery and ESC temperatures "
    "(sensor_baro, sensor_accel, vehicle_air_data, airspeed, battery_status, esc_status).",
    "No temperature in this log (sensor_baro, sensor_accel, battery_status, esc_status).",
    (SeriesPanel("temperature [°C]", (Series("sensor_baro", "temperature", "barometer"),
                                      Series("vehicle_air_data", "baro_temp_celcius", "barometer (air data)"),
                                      Series("sensor_accel", "temperature", "accelerometer"),
                                      Series("airspeed", "air_temperature_celsius", "airspeed sensor"),
                                      Series("battery_status", "temperature", "battery", varying=True))
                 + tuple(Series("esc_status", f"esc[{i}].esc_temperature", f"ESC {i + 1}", varying=True)
                         for i in range(8))),), 220)

INNOVATION_RATIOS = SeriesSection(
    "innovation-ratios", "Estimator innovation test ratios", "Each measurement's innovation over its gate: "
    "above 1 the estimator rejects the measurement (estimator_status).",
    "No estimator test ratios in this log (estimator_status).",
    (SeriesPanel("test ratio [-]", tuple(Series("estimator_status", f"{name}_test_ratio", label) for name, label in (
        ("vel", "velocity"), ("pos", "horizontal position"), ("hgt", "height"), ("mag", "magnetometer"),
        ("hdg", "heading"), ("tas", "airspeed"), ("hagl", "height above ground"), ("beta", "sideslip")))),), 220)

CPU = SeriesSection(
    "cpu", "CPU and RAM", "Share of the processor busy and of the RAM in use (cpuload).",
    "No CPU load in this log (cpuload).",
    (SeriesPanel("load [0..1]", (Series("cpuload", "load", "CPU load"), Series("cpuload", "ram_usage", "RAM usage"))),),
    170)
