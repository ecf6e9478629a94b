"""ManiSkill3 environments for AuxDistill: the Fetch home world, the main tasks and the aux tasks.

Import-light on purpose (tasks.catalog is read during config validation). Map:
  catalog.py       the facts other code reads without the world (env ids, horizons, sizes, names)
  api.py           the learner's contract (the batched env, its obs and info keys)
  world_record.py  the world-state record that the task specs read
  task_specs.py    the TaskSpec base and the Rearrange spec; aux_tasks.py the aux specs
  registry.py      every spec by name; world_envs.py the env class of each id, registered
  registration.py  the ids in gymnasium's registry in any process
  world/           FetchHomeEnv (scene, robot, grasp, actions, progress, observation)
  category_pick.py the world with distractors (Category / Coordinate Pick)
  layout.py, objects.py, episodes.py  procedural rooms, object categories, the episode cache
  observations.py  raw observations -> the contract's keys
  scripted/        the scripted privileged controllers ("oracles")
  multitask/       the batched multi-task env (a CPU worker pool or one GPU batch)
"""
