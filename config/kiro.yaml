# kiro_hydraulic configuration, ROS 2 params-file format (every node reads the same file:
#   ros2 run kiro_hydraulic kiro_plant --ros-args --params-file config/kiro.yaml).
# One schema (kiro_hydraulic/config.py) validates it: names, types, lengths, ranges.
# Units are in the parameter names. Each value says where it comes from:
#   "paper, Table N / eq. N / sec. N"   or   "assumed: why".
# A scenario file in config/scenarios/ is layered on top of this one (scenario.* and task.*).
/**:
  ros__parameters:
    robot:
      dh_alpha_deg: [0.0, -90.0, 0.0, 0.0, 90.0, 90.0]      # paper, Table A1 (alpha_{i-1})
      dh_a_mm: [0.0, 200.0, 765.0, 582.0, 340.0, 0.0]       # paper, Table A1 (a_{i-1})
      dh_d_mm: [0.0, 0.0, 0.0, 0.0, 0.0, 400.0]             # paper, Table A1 (d_i)
      dh_theta_offset_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # paper, Table A1 (theta_i = q_i)
      tool_d_mm: 300.0                                      # paper, Table A1 tool row, read as d = 300 (docs/equations.md §1)
      gravity_m_s2: [0.0, 0.0, -9.81]                       # assumed: base z axis vertical, up
      link_mass_kg: [60.0, 45.0, 30.0, 15.0, 10.0, 8.0]      # assumed: not in paper; a ~170 kg, 2.6 m hydraulic arm (KIRO class)
      # assumed: COM at mid-link along the DH link direction (x_i for links 1-4, -y_5 for link 5, z_6 for link 6 + tool)
      link_com_m: [0.10, 0.0, 0.0,   0.3825, 0.0, 0.0,   0.291, 0.0, 0.0,   0.17, 0.0, 0.0,   0.0, -0.20, 0.0,   0.0, 0.0, 0.15]
      # assumed: slender-rod inertias about the COM (Ixx Iyy Izz Ixy Ixz Iyz per link, link axes)
      link_inertia_kgm2: [1.0, 1.0, 1.2, 0.0, 0.0, 0.0,
                          0.144, 2.19, 2.19, 0.0, 0.0, 0.0,
                          0.08, 0.85, 0.85, 0.0, 0.0, 0.0,
                          0.03, 0.145, 0.145, 0.0, 0.0, 0.0,
                          0.133, 0.02, 0.133, 0.0, 0.0, 0.0,
                          0.06, 0.06, 0.01, 0.0, 0.0, 0.0]
      armature_kgm2: [0.2, 0.2, 0.1, 0.1, 0.1, 0.3]          # assumed: reflected piston/rod and rotary-vane inertia
      # assumed: joint ranges = actuator ranges (cylinder fully retracted/extended at the limits);
      # chosen to cover the paper's task (tool from 2000 to beyond 2530 mm, z 150 to 440 mm)
      joint_lower_deg: [-30.0, -75.0, 0.0, -70.0, 60.0, -140.0]
      joint_upper_deg: [30.0, -5.0, 125.0, 25.0, 120.0, 140.0]  # joint 6: paper, Table 2 (280 deg range)
      q_initial_guess_deg: [0.0, -55.6, 111.3, -55.7, 90.0, -90.0]  # assumed: elbow-up seed for the x_initial IK

    hydraulics:
      bulk_modulus_pa: 1.5e9                # paper, Table 1
      discharge_coefficient: 0.62           # paper, Table 1
      oil_density_kg_m3: 861.0              # paper, Table 1
      supply_pressure_pa: 200.0e5           # paper, Table 1
      relief_pressure_pa: 250.0e5           # assumed: port relief (shock) valves 25 % above supply; case 1 peaks at 101 bar, valves closing on a moving arm reached 305 bar without them (decision 0014)
      tank_pressure_pa: 3.0e5               # paper, Table 1
      orifice_area_gradient_m: 0.0024       # paper, Table 1 (omega)
      valve_gain_m_per_v: [0.333e-3, 0.333e-3, 0.333e-3, 0.333e-3, 0.333e-3, 0.333e-3]  # paper, Table 1 (K_v)
      valve_voltage_limit_v: 10.0           # assumed: standard +-10 V proportional-valve amplifier input
      cylinder_bore_mm: [70.0, 80.0, 80.0, 70.0, 63.0]      # paper, Table 2
      cylinder_rod_mm: [45.0, 50.0, 50.0, 45.0, 40.0]       # paper, Table 2
      cylinder_stroke_mm: [192.0, 180.0, 200.0, 175.0, 100.0]  # paper, Table 2
      rotary_displacement_m3_per_rad: 1.023e-4              # paper, Table 2 (A_r)
      # assumed: triangle mounting L = sqrt(a^2 + b^2 - 2ab cos(q + phi)), b = 3a, sized so that the
      # full stroke spans the joint range above (docs/model.md)
      mount_a_mm: [200.0, 162.9, 114.2, 121.8, 104.2]
      mount_b_mm: [600.1, 488.6, 342.6, 365.5, 312.6]
      mount_phi_deg: [90.0, 130.0, 27.5, 112.5, 0.0]
      dead_volume_a_m3: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4]  # assumed: ~1.5 m of 1/2" hose + valve ports
      dead_volume_b_m3: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4]  # assumed: same on the rod side
      leakage_m3_per_s_pa: [2.0e-13, 2.0e-13, 2.0e-13, 2.0e-13, 2.0e-13, 2.0e-13]  # assumed: ~0.12 L/min at 100 bar (worn seals)
      # assumed: seal/viscous friction, N*s/m for cylinders 1-5, N*m*s/rad for the rotary actuator;
      # part of the lumped uncertainty Delta the controller does not model
      viscous_friction: [2000.0, 2000.0, 2000.0, 2000.0, 2000.0, 5.0]
      end_stop_stiffness: 5.0e6             # assumed: N/m, cylinder penalty spring beyond the stroke
      end_stop_damping: 2.0e4               # assumed: N*s/m, cylinder penalty damper beyond the stroke
      rotary_end_stop_stiffness: 5.0e4      # assumed: N*m/rad; with the ~0.3 kg*m^2 wrist: 400 rad/s, inside RK4's stability at 0.5 ms
      rotary_end_stop_damping: 200.0        # assumed: N*m*s/rad; c/I ~ 650 1/s (the cylinders' 2e4 gave 6.5e4 1/s: NaN at the stop)

    environment:
      wall_stiffness_n_per_m: 2000.0        # paper, Table 3 (K_e)

    sensors:
      encoder_noise_rad: 0.0                # assumed: 0 so runs are deterministic like the paper's; try 1.0e-5
      pressure_noise_pa: 0.0                # assumed: 0 (see above); try 2.0e4
      force_noise_n: 0.0                    # assumed: 0 (see above); try 0.5
      seed: 0                               # assumed: RNG seed of the sensor noise
      ft_force_range_n: 2000.0              # assumed: rated range of a wrist F/T sensor for a 100 N contact task (ATI Omega160 class: 2.5 kN)
      ft_torque_range_nm: 200.0             # assumed: rated torque range of that sensor class
      joint_limit_margin_deg: 5.0           # assumed: the end stops are stiff springs (< 0.1 deg at full load); 5 deg beyond a limit is no real angle
      pressure_min_pa: -1.0e+5              # assumed: vacuum (-1 bar gauge); the model cavitates at -0.95 bar (model/hydraulics.py)
      fault_clear_s: 0.02                   # assumed: 20 plausible samples end a sensor fault (a stream alternating lie and truth keeps the hold)
      joint_rate_limit_rad_s: 20.0          # assumed: 2x the fastest actuator at full valve opening, no load (rotary joint 6: ~10 rad/s; cylinders ~0.5 m/s, ~3-5 rad/s): docs/decisions/0011

    plant:
      dt_s: 0.001                           # paper, sec. 4.1 (sample time)
      substeps: 2                           # assumed: RK4 sub-steps per period; vs Radau (test_plant.py) 1.5e-6 rad, 0.012 bar at 2 (targets 1e-4 rad, 0.5 bar), 25 % faster than 4

    estimator:
      # assumed: bound on |q'''| for the SOED gains. A bound of 200 makes the differentiator lag a 25 rad/s joint
      # loop by tens of ms (measured: 8 Hz joint oscillation after a 10 mm step); 1000 keeps its discrete limit
      # cycle (~3.8 L dt^2 = 4 mrad/s) small against K1 (docs/control.md)
      lipschitz_rad_s3: [1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0]

    inner:
      # paper value 100 I6; changed because with our (assumed) inertias (M_ii = 126, 104, 40, 10, 3.1, 0.31 kg m^2 in
      # contact) it is a 1 s s1 time constant and the 40 rad/s force loop limit-cycles. K1 = ~48 M_ii (docs/control.md)
      K1: [5000.0, 5000.0, 2000.0, 500.0, 150.0, 15.0]
      # paper value 10 diag(1,1,1,1,1,2); changed to 25 (same 1:2 pattern): the tool must follow x_ref well above the
      # impedance force-loop crossover K_pf K_e / B_m = 40 rad/s (docs/control.md)
      lambda1: [25.0, 25.0, 25.0, 25.0, 25.0, 50.0]
      eta1: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]                  # paper, sec. 4.1
      sigma1: 1.0e-3                                        # paper, sec. 4.1
      # paper value 100 I6; changed: the actuator-force loop must be faster than the joint loop (K1/M ~ 48 rad/s),
      # and the leakage-induced e3 offset is ~ Psi C_leak / K2 (docs/control.md)
      K2: [300.0, 300.0, 300.0, 300.0, 300.0, 300.0]
      eta2: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]                  # paper, sec. 4.1
      sigma2: 1.0e-3                                        # paper, sec. 4.1
      # assumed: not given (eq. 19). K_Delta = 2 K1: with M s1' = -K1 s1 + Delta_hat - Delta the estimate is an integral
      # action on s1 with its pole at K_Delta/K1 = 2 rad/s, far below K1/M ~ 48 rad/s (K_Delta = 50 would put it at
      # 0.01 rad/s, i.e. no adaptation: steady y/z error 0.4/0.5 mm against 0.1/0.1 mm here, docs/control.md)
      K_delta: [10000.0, 10000.0, 4000.0, 1000.0, 300.0, 30.0]
      eta_delta: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]             # assumed: not given (eq. 19)
      K_cleak: [4.0e-33, 4.0e-33, 4.0e-33, 4.0e-33, 4.0e-33, 4.0e-33]  # assumed: not given (eq. 27); Psi*e3 ~ 1e19-1e20, so C_hat moves ~1e-13 m^3/(s Pa) per s
      eta_cleak: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]             # assumed: not given (eq. 27)
      y3d_derivative_cutoff_hz: 50.0                        # assumed: filtered derivative of y3d (docs/equations.md §3, open)

    impedance:
      # units N, mm, s inside the impedance law (docs/equations.md §8)
      D_m: [1.0e-3, 1.0e-3, 1.0e-3]         # paper, Table 3 (N*s^2/mm)
      B_m: [0.1, 0.1, 0.1]                  # paper, Table 3 (N*s/mm)
      K_m: [0.2, 0.2, 0.2]                  # paper, Table 3 (N/mm)
      K_pf: [2.0, 2.0, 2.0]                 # paper, Table 3
      K_if: [3.0, 3.0, 3.0]                 # paper, Table 3 (1/s)
      eta_f: [0.0, 0.0, 0.0]                # assumed: not given; 0 keeps the law continuous
      guarded_approach: true                # assumed: no first-contact overshoot (decision 0008); false = paper
      approach_speed_mm_s: 250.0            # assumed: x_ref speed along F_d before the force first reaches F_d (decision 0008)
      ik_gain: 200.0                        # assumed: 1/s, closed-loop inverse kinematics gain
      # assumed: ~70 % of the valve-flow-limited joint speeds (45-55 L/min at 10 V, docs/model.md), leaving the
      # stiff inner loop valve headroom for feedback: at ~80 % the valves saturate 3.4 % of case 1 (1.6 % here) and
      # the conventional re-contact comes at 8.46 s (8.41 s here, the tool tracks instead of saturating; docs/control.md)
      joint_speed_limit_rad_s: [1.05, 1.05, 1.4, 1.6, 2.1, 5.3]
      # assumed: after a hold (valves disabled, sensor fault) the tool turns back to the held orientation at
      # <= 0.2 rad/s (0.15 rad of realtime tracking error: 0.75 s) instead of at the joint speed limits (decision 0014)
      resume_rate_rad_s: 0.2
      workspace_min_mm: [1500.0, -300.0, -200.0]   # assumed: box x_ref is kept in (free-space wind-up guard)
      workspace_max_mm: [2560.0, 300.0, 700.0]     # assumed: x max just inside the reach with the held orientation

    tank:
      T_u_j: 32.0                           # paper, Table 3
      T_l_j: 0.1                            # paper, Table 3
      contact_fraction: 0.1                 # assumed: F/T confirms contact above 10 % of |F_d| (decision 0008)
      latch: true                           # assumed: a detected contact loss latches (protective stop)
      arm_dwell_s: 1.0                      # assumed: detector armed after 1 s of steady contact (docs/decisions/0003)
      arm_band: [0.5, 1.5]                  # assumed: steady contact = F_ext within 50-150 % of F_d

    shaping:
      d_max_mm: 0.1                         # paper, Table 3
      dx_s_mm: 0.01                         # paper, Table 3
      eps_set_mm: 1.0                       # assumed: back-off of the faded set point from x_contact
      fade_time_s: 0.2                      # assumed: C1 blend time to the faded set point
      delay_s: 0.01                         # assumed: time delay of the position comparison (Fig. 4)

    controller:
      variant: tank                         # tank | conventional (paper, sec. 4.2 baseline)
      inner: backstepping                   # the inner law: adaptive backstepping SMC (paper, eq. 9-27)

    graph:
      mode: lockstep                        # assumed: lockstep (reproducible) unless realtime is asked for
      cmd_timeout_s: 0.005                  # assumed: 5 control periods without a fresh command centre the valves
      lockstep_cmd_timeout_s: 2.0           # assumed: a lockstep period takes ~4 ms; 2 s without a command = controller dead
      disable_after_s: 0.1                  # assumed: 100 control periods; shorter trips are CPU hiccups on a loaded host (realtime)
      estimate_fallback_s: 1.0              # assumed: half the plant's watchdog timeout: the controller bridges a dead estimator first
      input_timeout_s: 0.05                 # assumed: 50 periods behind the newest measurement = stale (zero command)
      stamp_tolerance_s: 0.5                # assumed: above a node's stall + /clock lag on a loaded host (20 ms gave 441 false drops in realtime at load 20); a lie within it costs <= 0.5 s of that topic
      fault_report_period_s: 1.0            # assumed: input faults logged / sent to /diagnostics at most 1 Hz
      extra_subscribers: 0                  # assumed: kiro run sets 1 when the recorder runs
      status_readers: ""                    # assumed: none (kiro run sets kiro_run, its own reader of /diagnostics)
      trusted_writers: ""                   # assumed: closed: every input only from the topic table's publisher (docs/decisions/0021)
      inject: ""                            # assumed: no fault injection (kiro run --inject drop/delay/freeze sets it)
      realtime_aux_rate_hz: 100.0           # assumed: ground truth / visualisation at 100 Hz in realtime (docs/architecture.md)
      realtime_clock_readers: true          # assumed: the stamp checks (runtime/inputs.py) need sim time; false saves ~3 % CPU

    rt:
      enabled: true                         # assumed: realtime runs get the rt.* settings below (decision 0010)
      threads: all                          # assumed: every thread; discovery at normal priority stalled the loops 22-52 ms at a join (priority inversion: docs/decisions/0024)
      policy: fifo                          # assumed: SCHED_FIFO, as ros2_control's controller manager uses
      priority_io: 40                       # assumed: one priority for the whole graph (staggered ones stalled it: docs/architecture.md)
      priority_inner: 40                    # assumed: equal to the I/O (a lower-priority node stalled the higher ones)
      priority_outer: 40                    # assumed: equal, as above
      priority_recorder: 40                 # assumed: equal (starved at lower priority it lost samples and stalled writers)
      cpu_io: -1                            # assumed: no pinning (the scheduler places the loops)
      cpu_inner: -1                         # assumed: no pinning
      cpu_outer: -1                         # assumed: no pinning
      lock_memory: true                     # assumed: no page faults in the loops (root or CAP_IPC_LOCK needed)
      guard_ms: 100                         # assumed: 100 periods without blocking = a runaway loop: demote it
