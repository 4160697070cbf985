# flexctl step-response model, written by flexctl identify.
# Pairs are (CV, MV): coefficients a_1..a_Nm of the CV's response to a unit step of the
# MV [CV V per MV V at the actuator], slope a_Nm - a_{Nm-1} per sample (integrating).
# The checksum covers schema_version, ts_s, model_length and every pair: a file whose
# numbers were edited is refused. Metadata is informational.
schema_version: 1
ts_s: 0.01
model_length: 5
metadata:
  rig_name: "lab-rig"
  date: "2026-12-21T15:57:57Z"
  git_revision: "1a2ca19684ce"
  backend: "sim"
  samples: 5100
  plan:
    motor_amplitude_v: 2
    pzt_amplitude_v: 100
    motor_pulse_s: 0.5
    hold_s: 10
    rest_s: 5
    repeats: 1
    travel_limit_deg: 60
    prbs: false
  noise_v: {theta: 0.0004982524166765089, vibration: 0.0004954043241159032}
  fit_quality: {theta_motor: 0.05904311165061485, theta_pzt: 0.9535130766894195, vibration_motor: 0.87900