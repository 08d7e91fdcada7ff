# Parameters of every node of the stack, with the reference paper's values as defaults.
# Pass to any node with:  --ros-args --params-file config/excavator.yaml
# The batch runner reads the same file. SI units throughout.

/**:
  ros__parameters:
    # Excavator base (paper Appendix). Shared by the plant and the machine-side velocity loop.
    base:
      mass_kg: 10.0              # M
      inertia_a_kgm2: 1.0        # I_A, about point A
      wheel_inertia_kgm2: 0.001  # I_0
      track_width_m: 0.35        # L (half-track R = L/2)
      wheel_radius_m: 0.035      # r
      com_offset_m: 0.05         # d, A to C
      coriolis_form: skew        # 'skew' (corrected) or 'transcribed' (as printed, unstable)
      torque_limit_nm: 2.0       # wheel actuator saturation

excavator_plant:
  ros__parameters:
    plant:
      integration_step_s: 0.005  # fixed RK4 substep (no stiffness: agrees with 1 ms to < 1e-9 m, see tests)
      pose_period_s: 0.05        # clock-driven base pose sampling (Table 3)
      wheel_period_s: 0.01       # wheel encoder sampling (T_s = 10 ms)
      initial_x_m: 0.0
      initial_y_m: 0.0
      initial_theta_rad: 0.0
      start_delay_s: 0.5         # grace before the first sample (on the next whole second)
      wait_for_subscribers: 0    # start sampling once this many subscribers matched /machine/odom
      start_timeout_s: 10.0      # ... or after this long anyway (with a warning)
    tick_period_s: 0.002         # how often the node checks for due samples

velocity_controller:
  ros__parameters:
    gains:                       # Table 1 (PI, the table says PD)
      kp_v: 6.48
      ki_v: 56.9098
      kp_w: 2.05
      ki_w: 8.4803
    loop:
      torque_limit_nm: 2.0
      watchdog_timeout_s: 0.5    # no control packet for this long stops the base
      max_speed_m_s: 2.0         # commands beyond these bounds are refused
      max_turn_rate_rad_s: 5.0
      status_period_s: 0.1

position_controller:
  ros__parameters:
    gains:                       # Table 2
      k1: 18.2620
      k2: 18.75
      k3: 9.8229
      k4: 26.5370
      k5: 1.0164
      k6: 2.0028
    limits:                      # waypoint trajectory speed profile
      max_speed_m_s: 0.3
      max_turn_rate_rad_s: 0.8
      max_accel_m_s2: 0.3
    mission:
      goal_tolerance_m: 0.02
      settle_timeout_s: 5.0
      reference_time: stamp      # 'stamp' (measurement sample time) or 'arrival'

network_emulator:
  ros__parameters:
    uplink:                      # machine -> remote
      topics: [odom]
      channel:
        model: netem
        delay_s: 0.005
        jitter_s: 0.002
        loss_probability: 0.02
        seed: 1
    downlink:                    # remote -> machine
      topics: [cmd_vel, estop]
      channel:
        model: netem
        delay_s: 0.005
        jitter_s: 0.002
        loss_probability: 0.02
        seed: 2
    statistics_period_s: 1.0

operator_console:
  ros__parameters:
    workspace:                   # missions outside this rectangle are refused
      x_min: -10.0
      x_max: 10.0
      y_min: -10.0
      y_max: 10.0

recorder:
  ros__parameters:
    exclude_regex: "^/parameter_events$"
    discovery_period_s: 0.5
