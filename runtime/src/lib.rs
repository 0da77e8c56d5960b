//! # robrl-runtime
//!
//! How robrl's actor cores live and are driven: the `robrl` command line, experiments,
//! results files, tables, plots and benchmarks, and `robrl up`, the actors as processes under
//! a supervisor.
//!
//! | Module | What |
//! |---|---|
//! | [`actors`] | the actor adapters (cores from `robrl_actors` speaking the wire) and their shell |
//! | [`bench`](mod@bench) | `robrl bench` |
//! | [`cli`] | the command line's arguments |
//! | [`config`] | the `robrl up` config, checked once |
//! | [`domain`] | the run's domain kind and true world, shared by config, CLI and experiments |
//! | [`error_line`] | an error and its causes as one line, each cause once |
//! | [`logging`] | the logs of every process: level, format (text, JSON, journald), progress lines |
//! | [`names`] | the one parse of named enum values and its error |
//! | [`params`] | the parameter sets the CLI and the config share, each with its `check()` |
//! | [`experiment`] | in-process experiments (`robrl run`) and their output directory |
//! | [`plot`], [`report`], [`results`] | learning-curve plots, tables, the results file |
//! | [`inspect`] | `robrl inspect`: a recording summarised, one step in full, the run plotted |
//! | [`record`] | recordings of a run (MCAP): the recorder of `robrl up --record` and their reader |
//! | [`cameras`] | perception on recorded cameras (robrl recordings, ROS 2 bags): `robrl perceive` |
//! | [`replay`] | `robrl replay`: a recording's observations fed to a fresh learner and planner, every action checked |
//! | [`rundir`] | the runtime directory: control sockets and the iceoryx2 root of live runs |
//! | [`service_cli`] | `robrl status` and `robrl stop`, clients of a running `robrl up` |
//! | [`store`] | everything on disk: atomic writes, the journal, state files, cached priors |
//! | [`supervisor`] | starting, watching (heartbeats) and restarting the actor processes |
//! | [`transport`] | publishing, receiving and waiting: iceoryx2 between processes, a twin in-process |
//! | [`up`] | `robrl up`: the orchestration of one run |
//! | [`wire`] | what actors exchange: streams, messages, frames, the belief arena, services |

pub mod actors;
pub mod bench;
pub mod cameras;
pub mod chaos;
pub mod cli;
pub mod config;
pub mod domain;
pub mod error_line;
pub mod experiment;
pub mod inspect;
pub mod logging;
pub mod names;
pub mod optimum;
pub mod params;
pub mod plot;
pub mod record;
pub mod replay;
pub mod report;
pub mod results;
pub mod resume;
pub mod rundir;
pub mod service_cli;
pub mod store;
pub mod supervisor;
pub mod transport;
pub mod up;
pub mod wire;
