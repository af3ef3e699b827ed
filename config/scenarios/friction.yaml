# Case 3 (paper eq. 52): the rippled wall of case 2 ("also vary under the rippled framework", sec. 4.2) plus friction along z, F_fr = mu F_ext,x. Layered on config/kiro.yaml.
/**:
  ros__parameters:
    scenario:
      name: friction
      duration_s: 12.0                      # paper, sec. 4.1
      wall_x_mm: 2200.0                     # paper, eq. 51
      loss_time_s: 7.62                     # paper, eq. 51
      wall_x_after_mm: 2535.0               # paper, eq. 51
      wall_ramp_s: 0.0                      # paper: the wall steps (no ramp)
      ripple_amplitude_mm: 20.0             # paper, eq. 51
      ripple_period_s: 1.75                 # paper, eq. 51
      ripple_end_s: 7.0                     # paper, eq. 51
      friction_ratio: 0.001                 # paper, eq. 52 (mu)
    task:
      x_initial_mm: [2000.0, 0.0, 150.0]            # paper, sec. 4.2
      x_desired_start_mm: [2300.0, 0.0, 200.0]      # paper, sec. 4.2: x_d = (2300, 0, 200 + 20 t)
      x_desired_velocity_mm_s: [0.0, 0.0, 20.0]     # paper, sec. 4.2
      force_desired_n: [100.0, 0.0, 0.0]            # paper, sec. 4.2 (F_d, moments 0)
      tool_rpy_deg: [0.0, 90.0, 0.0]                # assumed: tool z axis along +x, into the wall; held
