# SPEC §4 item 7: every learned head of model.ablation, fed the depth of model.densifier.
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
heads:
  _target_: fusionnet.eval.methods.LearnedHeads
