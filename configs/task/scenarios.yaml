# The six-scenario task (fusionnet.eval.tasks.ScenarioEvaluation), included by data=all and the
# data=scenario<k> configs: every setting it reads, named once here and checked when it is built.
_target_: fusionnet.eval.tasks.ScenarioEvaluation
scenarios: ${data.scenarios}
test_seed: ${data.test_seed}
regions: ${eval.regions}
max_depth: ${eval.max_depth}
figures:
  _target_: fusionnet.eval.tasks.scenarios.Figures
  enabled: ${eval.figures}
  densifier: ${eval.figure_densifier}
  methods: ${eval.figure_methods}
motion: ${eval.motion}
motion_scenario: ${eval.motion_scenario}
cache_densified: ${eval.cache_densified}
cache_dir: ${eval.cache_dir}
