# @package _global_
# The default profile: the values in each group as they stand.
profile_name: default
