"""The flight page's sections beyond tracking and control, in the order of PX4 Flight Review.

Map, altitude, velocity, GPS, radio, outputs, spectra and spectrograms, raw sensors, vibration,
power, temperature, estimator and failsafe flags, CPU, sampling regularity and the log's
messages. They read the raw topics of :data:`flightlab.io.flight_topics.FLIGHT_PAGE_TOPICS`,
parsed for this page only; docs/flight-review-parity.md maps them to Flight Review's plots.
"""
from __future__ import annotations

from flightlab.flight import Flight
from flightlab.io.ulog.topics import RawTopics
from flightlab.report.flight_sections import table
from flightlab.report.flight_sections.flags import estimator_flags, failsafe_flags
from flightlab.report.flight_sections.map import map_section
from flightlab.report.flight_sections.messages import messages_section
from flightlab.report.flight_sections.sampling import sampling_section
from flightlab.report.flight_sections.series import draw_series
from flightlab.report.flight_sections.spectra import fifo_section, spectrogram_section, spectrum_section

XYZ = ("xyz[0]", "xyz[1]", "xyz[2]")
ACCEL = (("sensor_combined", ("accelerometer_m_s2[0]", "accelerometer_m_s2[1]", "accelerometer_m_s2[2]")),)
RATES = (("vehicle_angular_velocity", XYZ), ("sensor_combined", ("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]")))
ANGULAR_ACCELERATION = (("vehicle_angular_acceleration", XYZ),
                        ("vehicle_angular_velocity", ("xyz_derivative[0]", "xyz_derivative[1]", "xyz_derivative[2]")))
TORQUE = (("vehicle_torque_setpoint", XYZ), ("actuator_controls_0", ("control[0]", "control[1]", "control[2]")))
ROLL_PITCH_YAW = ("roll", "pitch", "yaw")


def flight_review_sections(s, flight: Flight, raw: RawTopics) -> None:
    """Add the sections to the page's section list ``s`` (:class:`flightlab.report.single._Sections`).

    Parameters
    ----------
    s : _Sections
    flight : Flight
        Its ``t0_us`` is the pages's time origin; its dropouts and format are stated.
    raw : RawTopics
        The flight's file read for the page
        (:func:`flightlab.io.flight_topics.read_flight_topics`).
    """
    t0 = flight.meta.t0_us
    map_section(s, raw)
    for section in (table.ALTITUDE, table.RATE_INTEGRAL, table.VELOCITY, table.VISUAL_ODOMETRY, table.AIRSPEED,
                    table.TECS, table.MANUAL_CONTROL, table.CONTROLS_1, table.ACTUATOR_OUTPUTS, table.ESC_RPM):
        draw_series(s, raw, t0, section)
    spectrum_section(s, raw, "actuator-fft", "Actuator controls spectrum", "1", TORQUE, ROLL_PITCH_YAW)
    spectrum_section(s, raw, "rate-fft", "Angular velocity spectrum", "rad/s", RATES, ROLL_PITCH_YAW)
    spectrum_section(s, raw, "angular-acc-fft", "Angular acceleration spectrum", "rad/s²", ANGULAR_ACCELERATION,
                     ROLL_PITCH_YAW)
    for section in (table.RAW_ACCEL, table.VIBRATION_METRICS):
        draw_series(s, raw, t0, section)
    spectrogram_section(s, raw, t0, "accel-spectrogram", "Acceleration spectrogram", "m/s²", ACCEL)
    spectrogram_section(s, raw, t0, "gyro-spectrogram", "Angular velocity spectrogram", "rad/s", RATES)
    spectrogram_section(s, raw, t0, "angular-acc-spectrogram", "Angular acceleration spectrogram", "rad/s²",
                        ANGULAR_ACCELERATION)
    spectrogram_section(s, raw, t0, "actuator-spectrogram", "Actuator controls spectrogram", "1", TORQUE)
    draw_series(s, raw, t0, table.RAW_GYRO)
    fifo_section(s, raw)
    for section in (table.MAGNETOMETER, table.DISTANCE, table.GPS_UNCERTAINTY, table.GPS_NOISE,
                    table.THRUST_AND_MAG, table.POWER, table.TEMPERATURE, table.INNOVATION_RATIOS):
        draw_series(s, raw, t0, section)
    estimator_flags(s, raw, t0)
    failsafe_flags(s, raw, t0)
    draw_series(s, raw, t0, table.CPU)
    sampling_section(s, raw, t0, flight.meta.dropouts, flight.meta.dropout_ms)
    messages_section(s, raw, t0, flight.meta.format == "mcap")
