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
    # Excavator arm (paper Appendix). Shared by the plant and the arm controller (which always
    # uses it without payload: the payload is unknown to the controllers).
    arm:
      boom_mass_kg: 1566.0
      stick_mass_kg: 735.0
      bucket_mass_kg: 432.0
      boom_inertia_kgm2: 14250.6
      stick_inertia_kgm2: 727.7
      bucket_inertia_kgm2: 224.6
      boom_length_m: 5.16
      stick_length_m: 2.59
      bucket_length_m: 1.33
      boom_com_m: 2.71
      stick_com_m: 0.64
      bucket_com_m: 0.65
      boom_com_angle_rad: 0.2566
      stick_com_angle_rad: 0.3316
      bucket_com_angle_rad: 0.3944
      boom_friction_nms: 0.0     # not given in the paper
      stick_friction_nms: 0.0
      bucket_friction_nms: 0.0
      gravity_m_s2: 9.81
      payload_kg: 0.0
    # Where the base may be sent and the arm's joint ranges: the console checks missions and arm
    # goals against these before sending, the position and arm controllers again on arrival.
    workspace:                   # missions outside this rectangle are refused [m]
      x_min: -10.0
      x_max: 10.0
      y_min: -10.0
      y_max: 10.0
    joint_limits:                # arm goals outside these joint ranges are refused [rad]
      boom_min_rad: -0.6
      boom_max_rad: 1.2
      stick_min_rad: -2.7
      stick_max_rad: -0.3
      bucket_min_rad: -2.8
      bucket_max_rad: 0.6
    # Live driving and arm jogging: the limits the remote side clamps requests to, and the consoles
    # (CLI, terminal, web station) ask by; one place for all of them.
    drive:
      deadman_s: 0.2             # a drive request holds this long; then the target is zero
      max_speed_m_s: 0.3
      max_turn_rate_rad_s: 0.8
      accel_m_s2: 1.0
      turn_accel_rad_s2: 3.0
      brake_m_s2: 3.0
      brake_turn_rad_s2: 8.0
    jog:
      deadman_s: 0.2
      max_rate_rad_s: 0.2
      accel_rad_s2: 1.0
      brake_rad_s2: 4.0
      max_age_s: 0.5             # a jog request stamped longer ago is refused
    operator:                    # the consoles' inputs
      normal_fraction: 0.67      # full deflection asks for this fraction of the limits (turbo: all of them)
      request_period_s: 0.05     # a held input is sent again this often
      estop_repeat_s: 1.0        # an e-stop engage or release is sent again for this long ...
      estop_repeat_hz: 10.0      # ... this often, against packet loss
      stale_after_s: 0.5         # the station marks data older than this stale and stops driving
      contact_full_scale_n: 5000.0  # the soil force on the bucket at which the gamepad rumbles at full strength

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
    wheel_brake:                 # machine-side fallback when wheel torque commands stop
      timeout_s: 0.1
      gain_nms_rad: 0.05
      max_command_age_s: 0.1     # a torque command answering an older wheel sample is refused
      max_command_lead_s: 0.01   # ... and one stamped ahead of the machine's clock
    arm:
      payload_kg: 500.0          # the plant's truth: the paper's unknown 500 kg load
    arm_plant:
      integration_step_s: 0.001  # fixed RK4 substep
      sample_period_s: 0.01      # clock-driven joint sampling (T_s = 10 ms)
      initial_boom_rad: 0.9339   # the dig cycle's carry pose
      initial_stick_rad: -2.1290
      initial_bucket_rad: -0.0049
      status_period_s: 0.1
      wrench_period_s: 0.05      # the soil's force on the bucket (for the operator's contact feedback)
    soil:                        # (11)-(13) at the bucket tip; see SoilParams for the sources
      specific_force_n_m2: 10000.0   # k1
      cut_width_m: 1.0               # b
      normal_ratio: 0.3              # Psi (paper: 0.1-0.45)
      ground_y_m: -1.5               # ground line below the boom pivot
      speed_epsilon_m_s: 0.05
      enabled: true
    arm_limits:                  # joint torque limits [N m]
      boom_nm: 600000.0
      stick_nm: 300000.0
      bucket_nm: 150000.0
    authority:                   # who may send the plant torque commands (SECURITY.md)
      wheel_torque_publishers: [velocity_controller]
      arm_torque_publishers: [arm_controller, network_emulator]
    arm_hold:                    # machine-side fallback when arm commands stop (PD + gravity)
      timeout_s: 0.1
      max_command_age_s: 0.05    # a torque command answering an older joint sample is refused
      max_command_lead_s: 0.01
      boom_kp_nm_rad: 5.0e+6
      stick_kp_nm_rad: 2.0e+6
      bucket_kp_nm_rad: 4.0e+5
      boom_kd_nms_rad: 1.2e+6
      stick_kd_nms_rad: 2.1e+5
      bucket_kd_nms_rad: 2.5e+4

camera:
  ros__parameters:
    camera:                      # the cab camera: its view rendered from the model and the plant's samples
      enabled: true              # false: no frames (the node idles; batch runs have no camera)
      rate_hz: 10.0              # frames per second (the highest: the adaptation may send fewer)
      width_px: 320
      height_px: 240
      hfov_rad: 1.6              # horizontal field of view
      mount_x_m: -0.8            # where it sits on base_link (x forward, y left, z up): the cab, left of the boom
      mount_y_m: 1.0
      mount_z_m: 2.3
      pitch_rad: 0.35            # looking down by this much
      yaw_rad: 0.0
      jpeg_quality: 70           # 1-100 (libjpeg-turbo)
      renderer: raster           # 'raster' (Pillow), 'vtk' (VTK offscreen, pip install vtk) or 'sized' (no image)
    adaptation:                  # giving way to the link, by the remote side's reports
      enabled: true              # false: always the setting above (a fixed camera)
      latency_target_s: 0.2      # lower quality, then resolution, then rate while frames are later than this
      report_timeout_s: 1.0      # no report for this long: the lowest setting
      hold_s: 0.5
      raise_after_s: 1.0         # within the target with room to spare for this long: one step up
      max_raise_after_s: 16.0    # ... the wait doubled after each step up taken back, up to this
      probe_window_s: 5.0        # ... when it is taken back within this long
      max_loss: 0.2              # more frames lost than this share between two reports: step down
    authority:
      state_publishers: [excavator_plant]
      mission_publishers: [network_emulator]   # the mission and the receiver's reports

camera_receiver:                 # the remote side's end of the camera: reports what came through
  ros__parameters:
    receiver:
      report_period_s: 0.25
      window_s: 1.0
    authority:
      image_publishers: [network_emulator]

velocity_controller:
  ros__parameters:
    gains:                       # Table 1 (PI, the table says PD)
      kp_v: 6.48
      ki_v: 56.9098
      kp_w: 2.05
      ki_w: 8.4803
    loop:
      torque_limit_nm: 2.0
      watchdog_timeout_s: 0.5    # no accepted control packet for this long stops the base
      max_command_age_s: 0.5     # a command answering an older pose sample is refused (see README)
      max_command_lead_s: 0.01   # ... and one stamped ahead of the machine's clock
      max_speed_m_s: 0.5         # the machine's own limits: setpoints are clamped to these ...
      max_turn_rate_rad_s: 1.5
      max_accel_m_s2: 1.0        # ... and slewed at most this fast (a stop is immediate)
      max_angular_accel_rad_s2: 3.0
      release_hold_s: 1.0        # an e-stop release this soon after an engage is ignored
      status_period_s: 0.1
      resume_policy: operator    # after a communication-loss stop: 'operator' (needs a release) or 'automatic'
    authority:                   # who may send /machine/cmd_vel and e-stop releases, and wheel states (SECURITY.md)
      allowed_publishers: [network_emulator]
      wheel_state_publishers: [excavator_plant]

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
      comm_loss_abort_s: 0.5     # a gap in state packets this long aborts the mission (0: pause and re-plan)
      retime_gap_s: 0.5          # with 0 above: a gap this long pauses the mission ...
      retime_settle_s: 0.5       # ... re-planned from the machine's pose once packets flow this long again
      max_waypoints: 200
      command_headroom: 0.05     # trajectories are timed within 95 % of the limits: room for corrections
      max_tracking_error_m: 0.25 # further from the reference: re-planned (0 above) or aborted, never chased
    authority:                   # who may send missions, and state packets (SECURITY.md)
      console_publishers: [operator_console, operator_web]
      state_publishers: [network_emulator]

arm_controller:
  ros__parameters:
    controller: rc               # 'ctc' (23) or 'rc' (24)-(35)
    placement: remote            # 'remote' or 'machine'; scripts/machine overrides it to 'machine'
    reference_time: stamp        # evaluate the reference at the sample's stamp, or 'arrival'
    ctc:
      kp: 150.0
      kv: 100.0
    rc:
      p12: 40.0
      mu: 3.5
      kd: 82.5
      kp: 3200.0
      max_payload_kg: 1114.644   # M_max = V_b rho
      # The paper's law is bound_form: paper with boundary_layer: 0 (pure switching); it is what
      # excavator-arm-compare reproduces. Over real processes and networks the loop needs delay
      # margin: the centred bound with a 50-unit boundary layer tracks within 3 mm (batch) up to
      # 10 ms one-way delay, where the paper's form with 1.0 reaches 0.1 m (bench/arm_delay.py).
      bound_form: centred        # 'paper' (-(M_bu + M_max) sgn f) or 'centred'
      boundary_layer: 50.0       # f in N m rad s^-1 kg^-1; 0 = pure switching
    goals:                       # who may send arm goals and joint samples, and how long a goal may last
      goal_publishers: [operator_console, operator_web, network_emulator]
      sample_publishers: [excavator_plant, network_emulator]
      max_duration_s: 600.0

network_emulator:
  ros__parameters:
    uplink:                      # machine -> remote
      topics: [odom, joint_states, arm_status, base_status, bucket_wrench, camera/image_raw/compressed,
               camera/camera_info]
      channel:
        model: netem
        delay_s: 0.005
        jitter_s: 0.002
        loss_probability: 0.02
        seed: 1
    downlink:                    # remote -> machine
      topics: [cmd_vel, estop, arm_torque_cmd, arm_goal, arm_jog, mission, camera/receiver_report]
      channel:
        model: netem
        delay_s: 0.005
        jitter_s: 0.002
        loss_probability: 0.02
        seed: 2
    statistics_period_s: 1.0

recorder:                        # topic selection, compression and splitting: excavator-record --help
  ros__parameters:
    discovery_period_s: 0.5      # how often the graph is searched for new topics
    statistics_period_s: 10.0    # a statistics line this often
