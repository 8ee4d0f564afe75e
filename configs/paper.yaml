# The calibrated environment of MODEL.md (section IV of the paper with its errata), every key with its
# meaning. Regenerate with `covert-hunt config --yaml > configs/paper.yaml`; tests/test_configs.py checks it
# equals the package's defaults. Use: `covert-hunt simulate --config configs/paper.yaml --set world.current=true`.
world:
  num_hunters: 3  # number of hunter AUVs M (hunter 1 jams, 2..M transmit); at most 15, so that an episode's vehicles share one SIMD chunk of the integrator
  arena_size: 1200.0  # side of the square arena [m]
  depth: 200.0  # operating depth z [m] (constant; enters nothing in 2-D)
  start_x: 500.0  # hunters' start centre x [m]
  start_y: 500.0  # hunters' start centre y [m]
  start_spread: 15.0  # radius of the hunters' start circle [m]
  target_min_start_distance: 300.0  # least target start distance [m]
  num_obstacles: 4  # number of circular obstacles
  obstacle_radius_min: 20.0  # smallest obstacle radius [m]
  obstacle_radius_max: 50.0  # largest obstacle radius [m]
  obstacle_clearance: 60.0  # free distance around start points [m]
  hunter_max_speed: 0.3  # hunter speed limit V_1 [m/s]
  target_max_speed: 0.2  # target speed limit V_2 [m/s]
  hunter_max_accel: 0.01  # hunter acceleration limit [m/s^2]
  target_max_accel: 0.02  # target acceleration limit [m/s^2]
  decision_period: 20.0  # decision period T_d [s]
  max_steps: 500  # episode horizon h [decisions]
  sensing_radius: 800.0  # hunters' sensing radius R_1 [m]
  attack_radius: 150.0  # capture radius R_2 [m]
  wall_block_distance: 8.0  # an arena wall nearer the target than this stands in for a hunter in the capture rule [m]: 2 V_2 T_d, what the target covers in two decisions (docs/model.md); 0: walls never block; results before 2026-12-17 used R_2 = 150 m
  encirclement_max_gap_deg: 180.0  # largest angular gap between hunters seen from the target at capture [deg]
  min_separation: 10.0  # r_min: hunter-hunter distance counted a collision [m]
  contact_checks: substep  # when contacts are resolved: substep (after every RK4 substep, inside the integration) or decision (once after each decision, the rule before 2026-12-17)
  target_sensing_radius: 250.0  # target's passive sonar range [m]
  alert_memory: 10  # decisions an alert lasts after the last detection
  current: false  # ocean current on (Gauss-Markov speed, random-walk direction)
  current_mean: 0.05  # mean current speed [m/s]
  current_sigma: 0.02  # stationary std of current speed [m/s]
  current_time_constant: 600.0  # current speed correlation time [s]
  current_max: 0.1  # current speed clip [m/s]
  current_turn_deg_per_min: 2.0  # direction random-walk std [deg/sqrt(min)]
dynamics:
  mass: 30.48  # rigid-body mass m [kg]
  inertia_z: 3.45  # yaw moment of inertia I_z [kg m^2]
  x_udot: -0.93  # surge added mass X_u' [kg]
  y_vdot: -35.5  # sway added mass Y_v' [kg]
  n_rdot: -4.88  # yaw added inertia N_r' [kg m^2]
  y_rdot: 1.93  # sway-yaw added mass coupling Y_r' = N_v' [kg m]
  x_uu: -1.62  # quadratic surge damping X_u|u| [kg/m]
  y_vv: -131.0  # quadratic sway damping Y_v|v| [kg/m]
  n_rr: -94.0  # quadratic yaw damping N_r|r| [kg m^2]
  y_uv: -28.6  # sway lift-damping Y_uv [kg/m]
  surge_time_constant: 20.0  # linear surge/sway damping time constant [s]
  yaw_time_constant: 1.0  # linear yaw damping time constant [s]
  max_force: 10.0  # surge thrust saturation |X| [N]
  max_moment: 1.0  # yaw moment saturation |N| [N m] (low-speed yaw thruster)
  max_turn_rate: 0.06  # reference-model turn-rate cap [rad/s] (the 1 N m moment sustains ~0.068 rad/s against yaw damping)
  accel_margin: 0.9  # reference acceleration as a fraction of a_max
  heading_bandwidth: 0.5  # heading PD natural frequency [rad/s]
  surge_gain: 0.2  # surge speed feedback gain [1/s]
  dt: 0.5  # integration step of RK4 [s] (error vs dt=0.05 s in docs/model.md)
acoustics:
  frequency_khz: 25.0  # carrier frequency f [kHz]
  spreading: 1.5  # spreading factor m (1 cylindrical, 2 spherical)
  shipping: 0.5  # shipping activity s
  wind_mps: 0.0  # wind speed w [m/s]
  bandwidth_hz: 5000.0  # receiver bandwidth B [Hz]
  tx_power_w: 0.1  # transmit power P_S [W] (Table I)
  jammer_power_w: 0.2  # jammer power N_j [W] (Table I 'N_T', an erratum)
covert:
  epsilon: 0.04  # covertness level eps; bound is D <= 2 eps^2
  channel_uses: 1  # channel uses L per transmitter per step
  detector: radiometer  # target's detector: 'radiometer' (eq. 7-8, every step on its own) or 'sequential' (CUSUM of the radiometer's log-likelihood ratios)
  sequential_threshold: 4.6  # CUSUM alarm threshold h [nats] (4.6 = ln 100)
reward:
  lam: 20.0  # lambda: weight of the spread sigma_s (eq. 16)
  zeta: 6000.0  # zeta: weight of (d_g* - d_g) (eq. 16)
  nu: 10.0  # nu: collision / covertness reward magnitude (eq. 17-18)
  desired_distance: 120.0  # d_g*: centroid-target distance for the bonus [m]
  distance_unit: 1000.0  # metres per distance unit inside eq. 16 (1 km)
sensing:
  target_noise: 0.0  # sigma [m] of one measurement of the target's position, per axis (0: exact, the paper's)
  target_sensors: 1  # independent measurements the formation fuses each decision: sigma / sqrt(k)
  dropout: 0.0  # probability that a decision's measurement is lost although a hunter is within R_1
