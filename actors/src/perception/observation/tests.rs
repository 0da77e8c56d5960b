//! Unit tests of the observation assembler (the parent module).

use super::*;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use robrl_domains::workspace::WorldState;

/// What perfect perception reports for a world state.
fn perceived(domain: &impl SimulatedDomain, state: &WorldState) -> ((f64, f64), Vec<u32>, Vec<u8>) {
    let ws = domain.workspace();
    let w_step = (0..ws.humans.len())
        .map(|j| u32::from(state.humans[j].stage))
        .collect();
    let on_table = (0..ws.n_tools)
        .map(|i| ws.copies - state.handed[i])
        .collect();
    (state.spot.position(), w_step, on_table)
}

/// Runs random episodes; every assembled observation must equal the simulator's, and
/// returns how many steps were assembled and how many refused as ambiguous.
fn compare<D: SimulatedDomain>(
    domain: &D,
    mut assembler: ObservationAssembler,
    seed: u64,
) -> (usize, usize) {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let (mut assembled, mut ambiguous) = (0, 0);
    for _ in 0..200 {
        assembler.reset_episode();
        let mut state = domain.sample_initial_state(&mut rng);
        for _ in 0..domain.horizon() {
            let action = rng.random_range(0..domain.num_actions());
            let t = domain.step(&state, action, &mut rng);
            let (position, w_step, on_table) = perceived(domain, &t.state);
            let input = StepPerception {
                robot_position_m: position,
                w_step: &w_step,
                on_table: &on_table,
                taken_tools: &[],
            };
            match assembler.assemble(&input) {
                Ok(obs) => {
                    assert_eq!(obs, t.obs, "action {action} into {:?}", t.state);
                    assert_eq!(obs.len(), domain.obs_schema().len());
                    assembled += 1;
                }
                Err(AssemblyError::AmbiguousTakenTool { .. }) => {
                    ambiguous += 1;
                    break;
                }
                Err(other) => panic!("perfect perception refused: {other}"),
            }
            state = t.state;
            if t.terminal {
                break;
            }
        }
    }
    (assembled, ambiguous)
}

#[test]
fn std_observations_equal_the_simulator_s() {
    for speeds in [[10, 20], [30, 10]] {
        let std = Speedy::new(&speeds).expect("valid");
        let (assembled, ambiguous) = compare(&std, ObservationAssembler::for_std(&std), 1);
        assert_eq!(ambiguous, 0, "known orders are never ambiguous");
        assert!(assembled > 2000);
    }
}

#[test]
fn otd_observations_equal_the_simulator_s_or_are_refused_as_ambiguous() {
    for order in [[0, 1, 2], [2, 0, 1]] {
        let otd = Otd::with_order(order);
        let (assembled, ambiguous) = compare(&otd, ObservationAssembler::for_otd(&otd), 2);
        assert!(assembled > 1000 && ambiguous > 0, "{assembled} {ambiguous}");
    }
}

#[test]
fn perception_that_breaks_the_physics_is_refused_without_changing_the_tracker() {
    let std = Speedy::new(&[10, 20]).expect("valid");
    let mut a = ObservationAssembler::for_std(&std);
    let tr = Spot::ToolReception.position();
    let d0 = Spot::Delivery(0).position();
    let step = |a: &mut ObservationAssembler, p: (f64, f64), w: [u32; 2], t: [u8; 3]| {
        a.assemble(&StepPerception {
            robot_position_m: p,
            w_step: &w,
            on_table: &t,
            taken_tools: &[],
        })
    };
    assert!(matches!(
        step(&mut a, d0, [0, 0], [1, 2, 2]),
        Err(AssemblyError::ImpossibleHandOver { .. })
    ));
    assert!(matches!(
        step(&mut a, tr, [0, 0], [0, 2, 2]),
        Err(AssemblyError::ImpossibleHandOver { left: 2, .. })
    ));
    assert!(matches!(
        step(&mut a, tr, [1, 0], [1, 2, 2]),
        Err(AssemblyError::ApproachAwayFromSpot { human: 0 })
    ));
    assert!(matches!(
        step(&mut a, d0, [1, 0], [2, 2, 2]),
        Err(AssemblyError::TakenToolNotInBasket { human: 0, tool: 0 })
    ));
    assert_eq!(a.basket(), &[0, 0, 0]);
    assert!(step(&mut a, tr, [0, 0], [1, 2, 2]).is_ok());
    assert_eq!(a.basket(), &[1, 0, 0]);
    assert!(matches!(
        step(&mut a, d0, [2, 0], [1, 2, 2]),
        Err(AssemblyError::CountJumped { .. })
    ));
    assert!(matches!(
        step(&mut a, tr, [0, 0], [2, 2, 2]),
        Err(AssemblyError::ToolReturned { tool: 0, .. })
    ));
    assert!(matches!(
        step(&mut a, (f64::NAN, 0.0), [0, 0], [1, 2, 2]),
        Err(AssemblyError::Position(..))
    ));
    let obs = step(&mut a, d0, [1, 0], [1, 2, 2]).expect("a delivery");
    assert_eq!(obs.as_slice(), &[1, 0, 0, 0, 0, 0, 0, 1, 0]);
    assert!(matches!(
        step(&mut a, d0, [0, 0], [1, 2, 2]),
        Err(AssemblyError::CountFell { .. })
    ));
}

#[test]
fn a_basket_sensor_resolves_an_unknown_order_and_is_checked_against_a_known_one() {
    let otd = Otd::with_order([1, 0, 2]);
    let mut a = ObservationAssembler::for_otd(&otd);
    let tr = Spot::ToolReception.position();
    let d0 = Spot::Delivery(0).position();
    let step = |a: &mut ObservationAssembler, p, w: u32, t: [u8; 3], seen: Option<u8>| {
        a.assemble(&StepPerception {
            robot_position_m: p,
            w_step: &[w],
            on_table: &t,
            taken_tools: &[seen],
        })
    };
    assert!(step(&mut a, tr, 0, [0, 1, 1], None).is_ok());
    assert!(step(&mut a, tr, 0, [0, 0, 1], None).is_ok());
    assert!(matches!(
        step(&mut a, d0, 1, [0, 0, 1], None),
        Err(AssemblyError::AmbiguousTakenTool { candidates, .. }) if candidates == [0, 1]
    ));
    assert!(matches!(
        step(&mut a, d0, 0, [0, 0, 1], Some(1)),
        Err(AssemblyError::TakenWithoutApproach { human: 0, tool: 1 })
    ));
    let obs = step(&mut a, d0, 1, [0, 0, 1], Some(1)).expect("resolved by the sensor");
    assert_eq!(obs.as_slice(), &[1, 1, 0, 0, 1]);

    let std = Speedy::new(&[10, 20]).expect("valid");
    let mut a = ObservationAssembler::for_std(&std);
    let get0 = StepPerception {
        robot_position_m: tr,
        w_step: &[0, 0],
        on_table: &[1, 2, 2],
        taken_tools: &[],
    };
    assert!(a.assemble(&get0).is_ok());
    let deliver0 = StepPerception {
        robot_position_m: d0,
        w_step: &[1, 0],
        on_table: &[1, 2, 2],
        taken_tools: &[Some(2), None],
    };
    assert!(matches!(
        a.assemble(&deliver0),
        Err(AssemblyError::TakenToolContradicts {
            seen: 2,
            expected: 0,
            ..
        })
    ));
}
