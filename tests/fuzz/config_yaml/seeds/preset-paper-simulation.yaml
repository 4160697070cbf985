# paper-simulation: the simulation study (section 4) of Hassan, Dubay, Li and Wang, "Active
# vibration control of a flexible one-link manipulator using a multivariable predictive
# controller", Mechatronics 17 (2007) 311-323. The paper gives the plant (Tables 1-3) and the
# horizons; the choices it leaves open are fixed here once (README, "How close to the paper") so
# that results stay comparable with its Table 4. Where the values come from:
# - plant: Tables 1-3 are the struct defaults and are not repeated here. N = 4 assumed modes,
#   zeta = 1 % on every mode with the bare beam's cantilever omega_i = sqrt(Ks_ii / M_ii) in
#   Eq. 9 (`cantilever`: Eq. 8 stiffness, no PZT films), the full PZT stiffness K_P
#   (the paper's diagonal form is the option `diagonal`), two PZT sites 25 mm long at 0.075 m and
#   0.15 m with a film on each side (4 films, one v_p), and the PVDF film on [0, 0.5] m with
#   Cc = 2.7e-6 F as printed in Table 3 (a parallel-plate estimate gives about 9e-9 F).
# - no actuator limits, no quantisation, no noise: the paper's law is unconstrained, so the DAQ
#   is ideal and both amplifiers have gain 1 and a limit of 1e9 V.
# - Ts = 10 ms, plant sub-step 1 ms, setpoint 45 deg, PDT tau 2.5 s on V_theta and 0 (alpha = 0)
#   on V_oc, Q = I, move suppression 0.1 on both MVs, bias correction (Eqs. 30-31), model length
#   30 s (none of these is printed in the paper); horizons P = 10 / 16 and nu = 2 / 3 (paper,
#   section 4).
# `flexctl config show --preset paper-simulation` prints every key with its unit.
preset: paper-simulation
rig_name: paper-simulation

plant:
  modes: 4
  modal_damping: 0.01
  damping_model: cantilever
  pzt:
    stiffness: full
    sites:
      - {start_m: 0.075, length_m: 0.025, films: 2, polarity: 1}
      - {start_m: 0.15, length_m: 0.025, films: 2, polarity: 1}
  pvdf:
    capacitance_f: 2.7e-6
    start_m: 0.0
    end_m: 0.5
  vibration_sensor: pvdf

amplifiers:
  motor: {gain_v_per_v: 1, limit_v: 1e9}
  pzt: {gain_v_per_v: 1, limit_v: 1e9}

daq:
  backend: sim
  ideal: true

sim:
  substep_ms: 1
  noise: {theta_v: 0, strain_v: 0}

loop:
  period_ms: 10
  realtime: best_effort

motion:
  setpoint_deg: 45

controller:
  scheme: MP
  model_length_s: 30
  prediction_horizon: {theta: 10, vibration: 16}
  move_horizon: {motor: 2, pzt: 3}
  pdt: {shape: first_order, theta_tau_s: 2.5, vibration_tau_s: 0}
  output_weight: {theta: 1, vibration: 1}
  move_suppression: {motor: 0.1, pzt: 0.1}
  correction: bias
  constraints:
    enabled: false
