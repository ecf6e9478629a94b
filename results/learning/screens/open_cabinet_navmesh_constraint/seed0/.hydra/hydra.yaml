hydra:
  run:
    dir: results/learning/screens/open_cabinet_navmesh_constraint/seed0
  sweep:
    dir: results/${sweep}
    subdir: ${variant}/seed${seed}
  launcher:
    _target_: hydra_plugins.auxdistill_launchers.launchers.GuardedBasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: RUN
  searchpath:
  - auxdistill-sweeps://sweeps
  callbacks:
    run_status:
      _target_: auxdistill.rundir.StatusCallback
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.run.dir=results/learning/screens/open_cabinet_navmesh_constraint/seed0
    - hydra.mode=RUN
    task:
    - progress_bar=false
    - experiment=cpu_open_cabinet
    - seed=0
    - world.base_motion=navmesh
    - world.handle_hold=constraint
  job:
    name: train
    chdir: false
    override_dirname: experiment=cpu_open_cabinet,progress_bar=false,seed=0,world.base_motion=navmesh,world.handle_hold=constraint
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.2
    version_base: '1.3'
    cwd: /work/bench-52111f2
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/bench-52111f2/conf
      schema: file
      provider: main
    - path: sweeps
      schema: auxdistill-sweeps
      provider: hydra.searchpath in main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/bench-52111f2/results/learning/screens/open_cabinet_navmesh_constraint/seed0
    choices:
      experiment: cpu_open_cabinet
      scale: cpu_pick
      obs: state
      sim: cpu
      ppo: small_budget
      policy: small
      method: monolithic
      aux: none
      task: open_cabinet
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: sequential
      hydra/output: default
  verbose: false
