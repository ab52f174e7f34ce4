# @package _global_
# The sizes of the chosen groups as they are (scale=smoke shrinks them for seconds-long runs).
