# @package _global_
# The paper's sizes: 20 evaluation problems per family; a larger training set.
profile_name: paper
scene:
  n_train: 2000
  n_eval_per_family: 20
