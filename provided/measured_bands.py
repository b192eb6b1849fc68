"""Mean episode lengths with the default settings, per (instruction set, band):
one list per training seed, one mean per round, and the conditions they were
measured under. Written by the staff's bench_bands --record; do not edit by hand.
The bands they are checked against: provided/bands.py; health reads the
conditions (experiments/knobs.py's changed_since_recorded).
"""

MEASURED = {('native', 'bc_reg_hard'): [[239], [338], [261], [238], [257], [240], [238], [245], [245], [238]],
 ('native', 'bc_reg_easy'): [[1000], [1000], [1000], [1000], [1000]],
 ('native', 'dagger_hard'): [[248, 284, 1000, 982, 1000], [358, 381, 931, 1000, 1000],
                             [252, 300, 972, 925, 991], [238, 719, 1000, 1000, 1000],
                             [256, 371, 906, 1000, 1000], [261, 834, 1000, 1000, 1000],
                             [241, 613, 1000, 1000, 1000], [400, 930, 1000, 1000, 1000],
                             [389, 501, 1000, 1000, 1000], [266, 575, 960, 1000, 1000]],
 ('native', 'bc_flow_hard'): [[992.38], [1000.0], [998.38], [990.76], [972.52]],
 ('AVX2', 'bc_reg_hard'): [[239], [340], [264], [238], [258], [240], [238], [245], [245], [238]],
 ('AVX2', 'bc_reg_easy'): [[1000], [1000], [1000], [1000], [1000]],
 ('AVX2', 'dagger_hard'): [[248, 277, 838, 1000, 1000], [369, 321, 1000, 1000, 1000],
                           [252, 644, 862, 972, 1000], [238, 773, 1000, 1000, 1000],
                           [256, 462, 988, 1000, 1000], [270, 620, 994, 1000, 1000],
                           [241, 611, 1000, 1000, 1000], [399, 961, 977, 1000, 1000],
                           [389, 635, 1000, 1000, 1000], [266, 582, 994, 998, 1000]],
 ('AVX2', 'bc_flow_hard'): [[992.38], [1000.0], [998.38], [990.76], [972.52]],
 ('SSE4_2', 'bc_reg_hard'): [[239], [322], [264], [238], [258], [240], [238], [246], [244], [238]],
 ('SSE4_2', 'bc_reg_easy'): [[1000], [1000], [1000], [1000], [1000]],
 ('SSE4_2', 'dagger_hard'): [[248, 285, 864, 1000, 1000], [354, 436, 1000, 1000, 1000],
                             [248, 332, 732, 995, 991], [238, 751, 1000, 1000, 1000],
                             [256, 396, 988, 1000, 1000], [261, 881, 995, 995, 1000],
                             [241, 775, 1000, 1000, 1000], [405, 969, 968, 1000, 1000],
                             [389, 544, 999, 1000, 1000], [266, 569, 987, 998, 1000]],
 ('SSE4_2', 'bc_flow_hard'): [[992.38], [1000.0], [998.38], [990.76], [972.52]]}

MEASURED_WITH = {'GapTrackingExpert': {'commit_dist': 0.218, 'smoothing': 0.2},
 'env.flappy.ACTION_MEANING': {'drift': 'speed', 'easy': 'height', 'hard': 'height'},
 'env.flappy.BIRD_RADIUS': 0.025,
 'env.flappy.BIRD_START_Y': (0.4, 0.6),
 'env.flappy.BIRD_X': 0.25,
 'env.flappy.DEFAULT_PIPE_SPEED': 0.005,
 'env.flappy.DIFFICULTIES': ('easy', 'hard', 'drift'),
 'env.flappy.DOUBLE_GAP_CENTRES': (0.72, 0.28),
 'env.flappy.EASY_GAP_RANGE': (0.25, 0.75),
 'env.flappy.FIRST_PIPE_X': 0.715,
 'env.flappy.GAP_HALF_HEIGHT': 0.12,
 'env.flappy.GUST_STD': 0.0002,
 'env.flappy.HARD_SINGLE_GAP_RANGE': (0.45, 0.55),
 'env.flappy.INERTIA': 0.15,
 'env.flappy.MAX_EPISODE_STEPS': 1000,
 'env.flappy.MAX_SPEED': 0.02,
 'env.flappy.PIPE_SPACING': 0.75,
 'env.flappy.PIPE_WIDTH': 0.08,
 'env.flappy.SPEED_GAIN': 0.12,
 'expert.COMMANDS': ('height', 'speed'),
 'provided.chunks.ACTION_CHUNK': 20,
 'provided.chunks.EXECUTE_STEPS': 10,
 'settings': {'bc_flow_hard': '{"batch_size": 256, "demo_episodes": 100, "eval_episodes": 100, '
                              '"lr": 0.003, "steps": 700}',
              'bc_reg_easy': '{"batch_size": 256, "demo_episodes": 50, "eval_episodes": 100, "lr": '
                             '0.003, "steps": 1500}',
              'bc_reg_hard': '{"batch_size": 256, "demo_episodes": 50, "eval_episodes": 100, "lr": '
                             '0.003, "steps": 1500}',
              'dagger_hard': '{"batch_size": 256, "beta": 0.0, "beta_schedule": "none", '
                             '"demo_episodes": 20, "episodes_per_round": 20, "eval_episodes": 100, '
                             '"lr": 0.003, "lr_per_round": 0.0015, "rounds": 5, "steps": 1000, '
                             '"steps_per_round": 300}'}}
