# Simulated study participants (collectors/humans/participants.py): the env's expert with a person's
# imperfections drawn per participant (reaction delay 100-500 ms, steering noise and bias, missed
# situations, fatigue over the session, a share of wrong guidance). A participant takes over when
# the agent's mean action deviates from the expert's or the time to collision ahead is short, at
# most budget_interventions times per episode, each at most max_intervention_s long (then the car is
# handed back until the situation clears: without it a barely trained policy kept the trigger firing
# and the participants drove ~90 % of the steps); slot b is guided by participant b % num_participants.
defaults:
  - /schema/human@_here_: participant_population
  - _self_
step_s: ${env.dt_s}
budget_interventions: 10
max_intervention_s: 2.0
