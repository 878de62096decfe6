# hsv_ros parameters: one file for the direct engine and every node
# (`--ros-args --params-file config/hsv_params.yaml`). SI units unless the name
# says otherwise. Why these values: docs/tuning.md. Defaults and ranges: each component's
# PARAMETERS (hsv_ros/sensors.py, hsv_ros/control/controller.py, ...; docs/controllers.md).
/**:
  ros__parameters:
    control_rate_hz: 100.0          # controller rate; plant and reference step with it
    paper_literal: false            # true: the paper's law exactly (bumpless_start, reference_governor,
                                    # saturation_aware_adaptation, normalised_adaptation off); docs/design.md
    elevator_limit_deg: 20.0        # actuator limits: the plant applies them, reference and controller
    beta_min: 0.05                  # see when an output sits at one
    beta_max: 1.5
    elevator_time_constant: 0.05    # s (the paper gives none; 0.05 s is common); with the rate limit, the
    elevator_rate_limit_deg_s: 50.0 # controller's rate-aware adaptation knows when the elevator runs at it
    allow_runtime_changes: true     # accept ros2 param set & co. while running (logged and recorded with their
                                    # stamp); hsv sil sets it false unless --allow-runtime-changes

hsv_plant_node:
  ros__parameters:
    uncertainty_case: nominal       # nominal, plus40, minus40, thrust_low_drag_high, moment_low_lift_high, random<seed>
    duration: 200.0                 # s; the prefiltered references settle well before
    plant_substeps: 2               # RK4 steps per 10 ms control period (5 ms; 1 ms differs by < 1e-6)
    V0: 4590.3                      # paper Section 4 initial state
    h0: 33528.0
    gamma0: 0.0
    theta0: 0.0
    Q0: 0.0
    engine_wn: 20.0
    engine_zeta: 0.7
    envelope_alpha_deg: 20.0        # the run stops (diverged, exit 1) when the state leaves these limits
    envelope_Q_deg_s: 30.0
    envelope_V_min: 1000.0
    envelope_V_max: 8000.0
    envelope_h_min: 10000.0
    envelope_h_max: 60000.0
    sensor_profile: ideal
    sensor_noise_scale: 1.0
    sensor_delay_periods: 0
    sensor_dropout: 0.0
    sensor_seed: 0
    sensor_noise_V: 0.0
    sensor_noise_h: 0.0
    sensor_noise_gamma: 0.0
    sensor_noise_theta: 0.0
    sensor_noise_Q: 0.0
    sensor_bias_V: 0.0
    sensor_bias_h: 0.0
    sensor_bias_gamma: 0.0
    sensor_bias_theta: 0.0
    sensor_bias_Q: 0.0
    sensor_drift_V: 0.0
    sensor_drift_h: 0.0
    sensor_drift_gamma: 0.0
    sensor_drift_theta: 0.0
    sensor_drift_Q: 0.0
    sensor_drift_tau_V: 0.0
    sensor_drift_tau_h: 0.0
    sensor_drift_tau_gamma: 0.0
    sensor_drift_tau_theta: 0.0
    sensor_drift_tau_Q: 0.0
    sensor_quant_V: 0.0
    sensor_quant_h: 0.0
    sensor_quant_gamma: 0.0
    sensor_quant_theta: 0.0
    sensor_quant_Q: 0.0
    navigation: auto
    navigation_measurement_scale: 1.0
    navigation_process_V: 0.05
    navigation_process_gamma: 0.0001
    navigation_process_Q: 0.1
    navigation_air_data_errors: consider
    navigation_alignment_time: 10.0
    navigation_nis_gate: 40.0
    navigation_divergence_time: 1.0
    fault_elevator_effectiveness: 1.0
    fault_elevator_effectiveness_onset: 0.0
    fault_elevator_stuck: false
    fault_elevator_stuck_onset: 0.0
    fault_elevator_bias_deg: 0.0
    fault_elevator_bias_onset: 0.0
    fault_thrust_effectiveness: 1.0
    fault_thrust_onset: 0.0
    density_factor: 1.0
    scale_height_factor: 1.0
    gust_amplitude: 0.0
    gust_onset: 0.0
    gust_length: 4590.3
    turbulence_sigma_w: 0.0
    turbulence_length: 533.4
    turbulence_seed: 0
    lockstep: true
    real_time_factor: 1.0           # free-run only
    command_timeout: 5.0            # lock-step: wall-clock s to wait for a command
    timeout_policy: abort           # hold | abort
    max_held_commands: 10           # hold: periods in a row on a held command before the run is aborted
    peer_change_policy: abort       # abort | report: controller or reference gone or restarted mid-run
    peer_wait_timeout: 30.0         # wall-clock s to wait for the other nodes to match

hsv_reference_node:
  ros__parameters:
    k_h: 1.1437e-4                  # eq. (3), 1/m
    k_i: 2.6687e-5                  # eq. (3), 1/(m s)
    V_wn: 0.1                       # velocity prefilter, rad/s (peak V_c' 3.9 m/s^2 for the 100 m/s step)
    V_zeta: 0.9
    h_wn: 0.05                      # altitude prefilter, rad/s (0.1 made cases diverge)
    h_zeta: 0.9
    bumpless_start: true            # start from the vehicle's state (h_c' = V0 sin gamma0, gamma_c(0) = gamma0)
    bumpless_wn: 0.08               # rad/s: the engagement transient that carries h_c'(0) away (critically damped)
    bumpless_order: 3               # 2, or 3: the engagement transient (s + w)^3, which asks no pull-up at engagement
    reference_governor: true        # prefilters wait for the vehicle while beta / delta_e sit at a limit
    governor_gain: 1.0              # 1/s, closed-loop reference model feedback while governed
    V_step: 100.0                   # m/s, relative to the initial velocity
    h_step: 1000.0                  # m, relative to the initial altitude

hsv_controller_node:
  ros__parameters:
    controller: ii                  # hsv_ros.control.registry: ii (the I&I controller), ce (CE baseline), oracle
    lam: 20.0                       # regressor filter pole lambda, rad/s
    k_V: 0.08
    r_V: 0.5205
    k_gamma: 0.3
    r_gamma: 1.538e+8               # |Phi_gamma| ~ 1.4e-3: r scales with 1/|Phi|^2
    k_theta: 0.25
    k_Q: 3.0
    r_Q: 10.62
    saturation_aware_adaptation: true  # no estimate pushes a saturated command further into its limit
    normalised_adaptation: true     # r_Q f (q_ref/qbar)^2, r_gamma and k_gamma qbar/q_ref, r_V capped (docs/design.md)
    adaptation_q_ref: 132081.0      # Pa, the paper's initial condition (where r_Q and r_gamma were tuned)
    adaptation_r_Q_factor: 2.0      # normalised_adaptation: r_Q x 2 at q_ref (off-trim starts; docs/envelope.md)
    command_filter_wn: 25.0         # theta_c command filter, rad/s
    robust_adaptation: true         # robust I&I under noise: the modifications below (docs/design.md)
    dead_zone_V: 0.0                # m s, dead zone on V~_f; 0: none
    dead_zone_gamma: 0.0            # rad s, dead zone on gamma~_f; 0: none
    dead_zone_Q: 0.0                # rad, dead zone on Q~_f; 0: none
    estimate_projection: false      # project P_hat + delta on the +-40 % box (widened)
    estimate_box_margin: 0.1        # the box widened by this x the largest width of each vector
    sigma_modification: 0.0         # 1/s, leakage of an estimate outside the box back to it; 0: none
    fpa_reference_filter_wn: 0.0    # rad/s, filter on the gamma_c, gamma_c' the FPA loop tracks; 0: none
    gamma_filter_wn: 0.0            # rad/s, filter on the measured gamma of the FPA loop; 0: none
    alpha_c_filter_wn: 0.0          # rad/s, filter on the angle of attack asked (theta_c - gamma); 0: none
    gamma_observer_wn: 0.4          # rad/s, FPA observer on the lift model (flies ins_grade); 0: none
    gamma_observer_lift: 0.7        # its model's C_La over the nominal (0.6-1.4, the +-40 % box)
    h_observer_gain: 1.0            # 1/s, with it: altitude observer; gamma_c, gamma_c' at its h, gamma_hat
    gamma_observer_innovation_wn: 3.0  # rad/s, with it: filter on its innovation; 0: none
    rate_aware_adaptation: true     # saturation-aware adaptation also at the elevator's rate limit
    # controller ce (the CE baseline, docs/tuning.md): P_hat' = Proj(Gamma D Phi e), D = box widths squared
    Gamma_V: 0.0003
    Gamma_gamma: 10000.0
    Gamma_Q: 10.0
    Gamma_C_La: 1000000.0             # the command-filter compensator's C_La estimate
    adaptation_gain_factor: 1.0     # sweep knob: r (ii) and Gamma (ce) times this; not an addition
    oracle_case: ''                 # controller oracle: '' = the run's uncertainty_case (only the oracle reads it)
