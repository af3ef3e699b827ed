# The contact-loss detector's generalisation matrix: the same arm in other geometries, forces and loss
# shapes than the paper's case 1-3. Each case is a scenario file plus parameter overrides (schema names);
# every case runs with each controller, with the sensor noise off and on. The acceptance check
# (kiro_hydraulic/sim/acceptance.py) classifies each run from its F/T signal, not from this file.
#   python bench/bench_detector_matrix.py            # the whole matrix, table + pass count
#   kiro sweep --matrix config/matrix/detector.yaml --out DIR
# x_d = 2300 mm (the scenarios' task), F_d = 100 N along +x, wall 2200 mm, K_e = 2 N/mm unless overridden.
controllers: [tank, conventional]
noise:                                    # the "noise on" runs: realistic sensors
  sensors.force_noise_n: 0.5              # F/T force noise std [N]
  sensors.encoder_noise_rad: 1.0e-5       # encoder noise std [rad]
  sensors.pressure_noise_pa: 2.0e4        # pressure noise std [Pa] (0.2 bar)
after_event_s: 1.5                        # each run ends this long after the wall event has finished [s]
cases:
  # the paper's cases (loss at 7.62 s to 2530 / 2535 mm)
  - {name: paper case 1, scenario: step_wall}
  - {name: paper case 2, scenario: rippled_wall}
  - {name: paper case 3, scenario: friction}
  # loss time 3-10 s
  - {name: loss at 3 s, scenario: step_wall, params: {scenario.loss_time_s: 3.0}}
  - {name: loss at 5 s, scenario: step_wall, params: {scenario.loss_time_s: 5.0}}
  - {name: loss at 10 s, scenario: step_wall, params: {scenario.loss_time_s: 10.0}}
  # desired force 40-250 N
  - {name: F_d 40 N, scenario: step_wall, params: {task.force_desired_n: [40.0, 0.0, 0.0]}}
  - {name: F_d 60 N, scenario: step_wall, params: {task.force_desired_n: [60.0, 0.0, 0.0]}}
  - {name: F_d 150 N, scenario: step_wall, params: {task.force_desired_n: [150.0, 0.0, 0.0]}}
  - {name: F_d 200 N, scenario: step_wall, params: {task.force_desired_n: [200.0, 0.0, 0.0]}}
  - {name: F_d 250 N, scenario: step_wall, params: {task.force_desired_n: [250.0, 0.0, 0.0]}}
  # wall position 2100-2400 mm, both sides of x_d = 2300 mm (loss to 2530 mm)
  - {name: wall 2100 mm, scenario: step_wall, params: {scenario.wall_x_mm: 2100.0}}
  - {name: wall 2150 mm, scenario: step_wall, params: {scenario.wall_x_mm: 2150.0}}
  - {name: wall 2240 mm, scenario: step_wall, params: {scenario.wall_x_mm: 2240.0}}
  - {name: wall 2280 mm, scenario: step_wall, params: {scenario.wall_x_mm: 2280.0}}
  - {name: wall 2350 mm, scenario: step_wall, params: {scenario.wall_x_mm: 2350.0, scenario.wall_x_after_mm: 2500.0}}
  - {name: wall 2400 mm, scenario: step_wall, params: {scenario.wall_x_mm: 2400.0}}
  # the wall steps away by 5-330 mm at 7.62 s (330 mm = paper case 1)
  - {name: step away 5 mm, scenario: step_wall, params: {scenario.wall_x_after_mm: 2205.0}}
  - {name: step away 20 mm, scenario: step_wall, params: {scenario.wall_x_after_mm: 2220.0}}
  - {name: step away 30 mm, scenario: step_wall, params: {scenario.wall_x_after_mm: 2230.0}}
  - {name: step away 45 mm, scenario: step_wall, params: {scenario.wall_x_after_mm: 2245.0}}
  - {name: step away 60 mm, scenario: step_wall, params: {scenario.wall_x_after_mm: 2260.0}}
  - {name: step away 100 mm, scenario: step_wall, params: {scenario.wall_x_after_mm: 2300.0}}
  # the wall steps towards the tool (impacts)
  - {name: step towards 15 mm, scenario: step_wall, params: {scenario.wall_x_after_mm: 2185.0}}
  - {name: step towards 50 mm, scenario: step_wall, params: {scenario.wall_x_after_mm: 2150.0}}
  # recession ramps: the wall moves away 330 mm over 0.2-3 s, or 45 mm over 3 s
  - {name: recede 330 mm in 0.2 s, scenario: step_wall, params: {scenario.wall_ramp_s: 0.2}}
  - {name: recede 330 mm in 0.5 s, scenario: step_wall, params: {scenario.wall_ramp_s: 0.5}}
  - {name: recede 330 mm in 1 s, scenario: step_wall, params: {scenario.wall_ramp_s: 1.0}}
  - {name: recede 330 mm in 3 s, scenario: step_wall, params: {scenario.wall_ramp_s: 3.0}}
  - {name: recede 45 mm in 3 s, scenario: step_wall, params: {scenario.wall_x_after_mm: 2245.0, scenario.wall_ramp_s: 3.0}}
  # ripple amplitude 10-35 mm (paper 20 mm: case 2)
  - {name: ripple 10 mm, scenario: rippled_wall, params: {scenario.ripple_amplitude_mm: 10.0}}
  - {name: ripple 30 mm, scenario: rippled_wall, params: {scenario.ripple_amplitude_mm: 30.0}}
  - {name: ripple 35 mm, scenario: rippled_wall, params: {scenario.ripple_amplitude_mm: 35.0}}
  # friction ratio 0-0.3 (on the rippled wall, as case 3; paper 0.001)
  - {name: friction 0.1, scenario: friction, params: {scenario.friction_ratio: 0.1}}
  - {name: friction 0.3, scenario: friction, params: {scenario.friction_ratio: 0.3}}
  # wall stiffness 1-4 N/mm (paper 2 N/mm)
  - {name: stiffness 1 N/mm, scenario: step_wall, params: {environment.wall_stiffness_n_per_m: 1000.0}}
  - {name: stiffness 4 N/mm, scenario: step_wall, params: {environment.wall_stiffness_n_per_m: 4000.0}}
