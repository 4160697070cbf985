# flexctl configuration: every key with its effective value (`flexctl config show`).
# Values start from the built-in preset named below; a rig file needs only the keys it
# changes. Comments give the meaning, the unit in brackets and the accepted values.
preset: lab-rig  # built-in preset the values start from; lab-rig|paper-simulation
rig_name: "lab-rig"  # name of the rig in telemetry and model files
plant:
  beam:
    density_kg_m3: 2700  # rho, beam density [kg / m^3]; > 0
    youngs_modulus_pa: 6.9e10  # E_b, beam Young's modulus [Pa]; > 0
    length_m: 1  # L, beam length [m]; > 0
    width_m: 0.035  # W_b, beam width [m]; > 0
    thickness_m: 0.0019  # t_b, beam thickness [m]; > 0
  hub:
    inertia_kg_m2: 0.14  # J_h, motor-fixture inertia [kg m^2]; > 0
    viscous_friction_nm_s_per_rad: 0.95  # B_m, viscous friction [N m s / rad]; >= 0
    torque_constant_nm_per_v: 0.06  # k_u, torque per motor volt [N m / V]; > 0
  potentiometer:
    gain_v_per_rad: 0.3979  # k_theta, potentiometer gain [V / rad]; > 0
  modes: 4  # N, assumed modes; in 1..10
  modal_damping: 0.01  # zeta_i on every mode; in [0, 1]
  damping_model: cantilever  # which omega_i enters H_ii = 2 zeta_i m_ii omega_i: the bare cantilever's (Eq. 9), the cantilever's with the PZT films' stiffness, or zeta on the coupled hub-beam modes; cantilever|cantilever_with_films|coupled
  mode_normalisation: unit_tip  # scaling of the mode shapes, phi_i(L) = 1 or rho A int phi_i^2 = 1 (physics does not depend on it); unit_tip|unit_mass
  pzt:
    d31_m_per_v: 1.75e-10  # d31 of the PZT films [m / V]; > 0
    youngs_modulus_pa: 6.5e10  # E_c of the PZT films [Pa]; > 0
    width_m: 0.025  # W_c of the PZT films [m]; > 0
    thickness_m: 5e-4  # t_c of the PZT films [m]; > 0
    capacitance_f: 2e-8  # C_c of one PZT film [F]; > 0
    stiffness: full  # PZT passive stiffness K_P: full matrix or the paper's diagonal; full|diagonal
    sites:  # PZT sites, films on [start_m, start_m + length_m]; at most 16 sites
      - start_m: 0.075  # r_s, distance from the hub [m]; >= 0
        length_m: 0.025  # r_e - r_s [m]; > 0
        films: 2  # films at this site (1 = one side, 2 = both sides); in 1..2
        polarity: 1  # sgn(z_c) of the site as wired; -1 or 1
      - start_m: 0.15  # r_s, distance from the hub [m]; >= 0
        length_m: 0.025  # r_e - r_s [m]; > 0
        films: 2  # films at this site (1 = one side, 2 = both sides); in 1..2
        polarity: 1  # sgn(z_c) of the site as wired; -1 or 1
  pvdf:
    d31_m_per_v: 2.3e-11  # d31 of the PVDF film [m / V]; > 0
    youngs_modulus_pa: 2e9  # E_c of the PVDF film [Pa]; > 0
    width_m: 0.035  # W_c of the PVDF film [m]; > 0
    thickness_m: 2e-4  # t_c of the PVDF film [m]; > 0
    capacitance_f: 2.7e-6  # C_c of the PVDF film (Table 3 prints 2.7e-6) [F]; > 0
    start_m: 0  # r_s, film start from the hub [m]; >= 0
    end_m: 0.5  # r_e, film end from the hub [m]; > 0
    polarity: 1  # sgn(z_c) of the film; -1 or 1
  strain_gauge:
    station_m: 0.05  # r_g, gauge centre from the hub [m]; >= 0
    gauge_factor: 2.1  # GF; > 0
    bridge_excitation_v: 5  # V_ex, bridge excitation [V]; > 0
    bridge_factor: 0.25  # bridge output per GF * strain * V_ex (quarter bridge 0.25); in (0, 1]
    amplifier_gain: 2000  # instrumentation amplifier gain [V / V]; > 0
  vibration_sensor: strain_gauge  # sensor of the vibration CV; pvdf|strain_gauge
  gear:
    backlash_rad: 0  # total gear dead band (0 = off) [rad]; >= 0
    coulomb_friction_nm: 0  # Coulomb friction at the hub (0 = off) [N m]; >= 0
    motor_inertia_kg_m2: 0.01  # motor-side inertia when backlash separates it [kg m^2]; > 0
    contact_stiffness_nm_per_rad: 2000  # gear mesh stiffness in contact [N m / rad]; > 0
amplifiers:
  motor:
    gain_v_per_v: 2.4  # motor volts per DAQ volt [V / V]; > 0
    limit_v: 24  # |motor voltage| limit [V]; > 0
  pzt:
    gain_v_per_v: 20  # PZT volts per DAQ volt [V / V]; > 0
    limit_v: 200  # |PZT voltage| limit [V]; > 0
daq:
  backend: sim  # DAQ backend (never chosen silently); sim|comedi
  resolution_bits: 16  # ADC/DAC resolution [bits]; in 1..24
  ideal: false  # sim only: no codes, ranges or rails; true|false
  theta_in:
    channel: 0  # potentiometer input channel; in 0..255
    min_v: -10  # potentiometer input range low end [V]
    max_v: 10  # potentiometer input range high end [V]
  strain_in:
    channel: 1  # vibration sensor input channel; in 0..255
    min_v: -10  # vibration input range low end [V]
    max_v: 10  # vibration input range high end [V]
  motor_out:
    channel: 0  # motor amplifier output channel; in 0..255
    min_v: -10  # motor output range low end [V]
    max_v: 10  # motor output range high end [V]
  pzt_out:
    channel: 1  # PZT amplifier output channel; in 0..255
    min_v: -10  # PZT output range low end [V]
    max_v: 10  # PZT output range high end [V]
  device: "/dev/comedi0"  # comedi device node
  calibration_file: ""  # comedi softcal file (empty = default path)
sim:
  substep_ms: 1  # plant integration step inside one period [ms]; in (0, 1000]
  seed: 42  # noise generator seed; in 0..18446744073709551615
  noise:
    theta_v: 5e-4  # noise std dev on the potentiometer signal [V]; >= 0
    strain_v: 5e-4  # noise std dev on the vibration signal [V]; >= 0
  motor_disturbance_v: 0  # constant voltage added at the motor [V]
  motor_disturbance_start_s: 0  # time the motor disturbance starts [s]; >= 0
  fault:
    kind: none  # injected sim fault; none|stuck|rail|nan|read_error|write_error|slow_read
    channel: theta  # input the fault hits; theta|strain
    at_s: 0  # time from which the fault is active [s]; >= 0
    slow_read_ms: 25  # extra read latency of slow_read (real-time runs) [ms]; in [0, 10000]
loop:
  period_ms: 10  # Ts, control period [ms]; in (0, 1000]
  realtime: best_effort  # without SCHED_FIFO / mlockall: refuse to start or warn; enforce|best_effort
  priority: 80  # SCHED_FIFO priority; in 1..99
  cpu: -1  # CPU the RT thread is pinned to (-1 = no affinity); in -1..1023
  overrun_burst: 5  # consecutive overruns that trip a fault; in 1..1000000
motion:
  setpoint_deg: 45  # theta_sp, joint angle setpoint [deg]; in [-360, 360]
controller:
  scheme: MP  # control scheme (paper section 4, plus the centralised 2x2); NC|MC|PC|MP|MIMO
  model_length_s: 30  # Nm * Ts, step-response length kept [s]; in (0, 600]
  prediction_horizon:
    theta: 30  # P for V_theta [samples]; in 1..1000
    vibration: 15  # P for the vibration CV [samples]; in 1..1000
  move_horizon:
    motor: 3  # nu for v_m [samples]; in 1..1000
    pzt: 2  # nu for v_p [samples]; in 1..1000
  pdt:
    shape: first_order  # projected desired trajectory; first_order|critically_damped
    theta_tau_s: 2.5  # PDT time constant on V_theta (0 = setpoint step) [s]; >= 0
    vibration_tau_s: 0  # PDT time constant on the vibration CV (0 = step) [s]; >= 0
  output_weight:
    theta: 1  # Q on V_theta rows [1 / V^2]; >= 0
    vibration: 0.003  # Q on vibration rows [1 / V^2]; >= 0
  move_suppression:
    motor: 2  # rho_m: lambda_m = rho_m sum a_theta,m,k^2; >= 0
    pzt: 0.1  # rho_p: lambda_p = rho_p sum a_vib,p,k^2; >= 0
  correction: observer  # disturbance correction (bias = Eqs. 30-31); bias|slope|observer
  observer:
    disturbance_noise_v: 1e-4  # observer: random-walk step of the v_m disturbance per sample [V]; > 0
    input_noise_v: 0.001  # observer: unmodelled noise on every MV [V]; >= 0
    sensor_noise_v: 5e-4  # observer: potentiometer noise std dev [V]; > 0
  constraints:
    enabled: true  # false = the paper's unconstrained law; true|false
    motor_rate_v: 24  # |du_m| per sample at the actuator [V]; > 0
    pzt_rate_v: 200  # |du_p| per sample at the actuator [V]; > 0
    theta_min_deg: -10  # soft lower joint angle limit [deg]
    theta_max_deg: 100  # soft upper joint angle limit [deg]
    vibration_limit_v: 9  # soft |vibration signal| limit [V]; > 0
    soft_penalty: 10000  # L1 penalty weight on soft-limit violations; > 0
    max_iterations: 50  # active-set iteration cap per sample; in 1..100000
supervisor:
  theta_limit_deg: 120  # |theta| beyond this trips a fault [deg]; in (0, 360]
  vibration_limit_v: 9.5  # |vibration signal| beyond this trips a fault [V]; > 0
  stuck_samples: 200  # identical raw readings in a row that count as stuck [samples]; in 2..1000000
  qp_iteration_limit_burst: 10  # QP iteration-limit samples in a row that trip a fault [samples]; in 1..1000000
  history_cycles: 200  # cycles kept for the fault report [cycles]; in 1..1000000
telemetry:
  ring_capacity: 65536  # SPSC ring size before records are dropped (and counted) [records]; in 16..16777216
identification:
  motor_amplitude_v: 2  # v_m pulse amplitude at the actuator [V]; > 0
  pzt_amplitude_v: 100  # v_p step amplitude at the actuator [V]; > 0
  motor_pulse_s: 0.5  # v_m pulse width [s]; > 0
  hold_s: 30  # hold after each step [s]; > 0
  rest_s: 5  # rest before each step [s]; >= 0
  repeats: 3  # repeats per MV; in 1..100
  travel_limit_deg: 60  # |theta| beyond this aborts the plan [deg]; in (0, 360]
  prbs: false  # PRBS excitation instead of pulses; true|false
