# flexctl step-response model, written by flexctl identify.
# Pairs are (CV, MV): coefficients a_1..a_Nm of the CV's response to a unit step of the
# MV [CV V per MV V at the actuator], slope a_Nm - a_{Nm-1} per sample (integrating).
# The checksum covers schema_version, ts_s, model_length and every pair: a file whose
# numbers were edited is refused. Metadata is informational.
schema_version: 2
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
  fit_quality: {theta_motor: 0.05904311165061485, theta_pzt: 0.9535130766894195, vibration_motor: 0.879009011953342, vibration_pzt: 0.18145179543095313}
  suggested_horizon: {theta_motor: 1, theta_pzt: 3, vibration_motor: 1, vibration_pzt: 2}
theta_motor:
  integrating: true
  slope: -0.0028491455389223867
  coefficients: [
    0.0003084303806441473, 0.0003768764665149049, 0.0005830546285757343, 0.00041525028313622457, -0.0024338952557861624]
theta_pzt:
  integrating: false
  slope: 0
  coefficients: [
    -1.1607489433469615e-07, -2.2585158585855281e-07, -3.1290444235907603e-07, -3.947579627440566e-07, -4.803883702609446e-07]
vibration_motor:
  integrating: false
  slope: 0
  coefficients: [
    -0.020804807849979283, -0.02487029795823026, -0.02639788881582697, -0.02702200656401427, -0.019758314412132785]
vibration_pzt:
  integrating: false
  slope: 0
  coefficients: [
    -6.988103519394633e-06, 9.987089650324633e-05, 0.0001267454730865782, 0.0002289374098565004, 0.00033435888094928703]
checksum: "fnv1a64:91cadfae6a978a9d"
end: true
