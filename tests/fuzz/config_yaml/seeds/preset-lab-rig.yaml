# lab-rig (the default preset): the physical rig of section 5 of Hassan, Dubay, Li and Wang,
# Mechatronics 17 (2007) 311-323: a model of the experiment's hardware, tuned by us, not fitted
# to the paper's Table 5 (README, "How close to the paper"). Backend sim runs it against the
# simulated rig (hardware in the loop without hardware); the lab PC's /etc/flexctl/flexctl.yaml
# selects comedi. Where the values come from:
# - plant: Tables 1-3 are the struct defaults and are not repeated here; Eq. 9 with the bare
#   beam's cantilever omega_i as in paper-simulation. The vibration CV comes from a foil strain
#   gauge near the root instead of the paper's PVDF film: station 0.05 m, gauge factor 2.1, 5 V
#   excitation, quarter bridge (0.25), instrumentation amplifier gain 2000.
# - DAQ: 16 bits on +-10 V on all four channels (potentiometer AI 0, strain AI 1, motor AO 0,
#   PZT AO 1); motor amplifier 2.4 V/V limited to +-24 V and PZT amplifier 20 V/V limited to
#   +-200 V; sensor noise 0.5 mV rms on both inputs, seed 42.
# - controller: the experiment's horizons P = 30 / 15 and nu = 3 / 2 (paper, section 5); Ts,
#   sub-step, setpoint, PDT and model length as in paper-simulation; the vibration weight and
#   the motor move suppression are tuned for the strain gauge (see the controller section). The
#   correction is the input-disturbance observer, which holds the angle under a constant
#   motor-side disturbance where the paper's bias leaves an offset. Constraints are on:
#   per-sample rate limits equal to the amplifier limits, soft joint limits -10..100 deg and a
#   soft vibration limit of 9 V, inside the supervisor's trip levels (120 deg, 9.5 V).
# - supervisor and identification: the struct defaults.
# `flexctl config show` prints every key with its unit.
preset: lab-rig
rig_name: lab-rig

plant:
  damping_model: cantilever
  strain_gauge:
    station_m: 0.05
    gauge_factor: 2.1
    bridge_excitation_v: 5
    bridge_factor: 0.25
    amplifier_gain: 2000
  vibration_sensor: strain_gauge

amplifiers:
  motor: {gain_v_per_v: 2.4, limit_v: 24}
  pzt: {gain_v_per_v: 20, limit_v: 200}

daq:
  backend: sim
  resolution_bits: 16
  ideal: false
  theta_in: {channel: 0, min_v: -10, max_v: 10}
  strain_in: {channel: 1, min_v: -10, max_v: 10}
  motor_out: {channel: 0, min_v: -10, max_v: 10}
  pzt_out: {channel: 1, min_v: -10, max_v: 10}
  device: /dev/comedi0
  calibration_file: ""

sim:
  substep_ms: 1
  seed: 42
  noise: {theta_v: 0.0005, strain_v: 0.0005}

loop:
  period_ms: 10
  realtime: best_effort

motion:
  setpoint_deg: 45

controller:
  scheme: MP
  model_length_s: 30
  prediction_horizon: {theta: 30, vibration: 15}
  move_horizon: {motor: 3, pzt: 2}
  pdt: {shape: first_order, theta_tau_s: 2.5, vibration_tau_s: 0}
  # The strain-gauge CV is ~100x the PVDF's scale per mm of tip: with Q = 1 on it and the paper's
  # rho_m = 0.1 the experiment horizons give an unstable MC/MP loop; Q_vib = 0.003 and
  # rho_m = 2 are the tuning that keeps every scheme stable here (see flexctl simulate).
  output_weight: {theta: 1, vibration: 0.003}
  move_suppression: {motor: 2, pzt: 0.1}
  # Offset-free on the integrating angle; noise model of the filter in controller.observer.
  correction: observer
  observer: {disturbance_noise_v: 1e-4, input_noise_v: 1e-3, sensor_noise_v: 5e-4}
  constraints:
    enabled: true
    motor_rate_v: 24
    pzt_rate_v: 200
    theta_min_deg: -10
    theta_max_deg: 100
    vibration_limit_v: 9
    soft_penalty: 1e4
    max_iterations: 50
