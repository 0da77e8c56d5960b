//! The physical tool-delivery workspace shared by OTD and STD (docs/spec.md sections 1-3).
//!
//! This module is the ground truth the robot lives in: the Turtlebot's spots and rooms, the
//! macro-action durations (the known robot dynamics `T_r`), Fetch handing tools into the basket,
//! and the humans with their hidden timers. It is deterministic: given a state and a
//! macro-action the outcome is fixed. Both the POMDP domains and (later) the simulated world
//! actor are built on it, so the planner's model of the robot and the world it acts in can
//! never disagree.
//!
//! Durations are computed in integer centimetres, `ceil(round(d, 2) / 0.6)`, so no floating
//! point edge case can shift a table entry.

use serde::{Deserialize, Serialize};

/// Most tools a workspace supports (basket bits fit a `u8` mask in OTD).
pub const MAX_TOOLS: usize = 8;
/// Most humans (one delivery spot each).
pub const MAX_HUMANS: usize = 2;
/// Turtlebot speed: centimetres per primitive step.
pub const SPEED_CM_PER_STEP: u32 = 60;
/// Stage duration of the OTD human, in primitive steps.
pub const OTD_STAGE_DURATION: i16 = 15;

/// A named place the Turtlebot stops at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Spot {
    /// Where every episode starts, `(0.0, 0.0)`.
    Start,
    /// The tool reception spot `TR = (1.5, 3.5)` in the tool room, where Fetch hands tools over.
    ToolReception,
    /// Delivery spot `D_j` of human `j`: `D0 = (6.0, 3.0)`, `D1 = (6.0, 2.0)`.
    Delivery(u8),
}

impl Spot {
    /// Position in centimetres.
    pub fn position_cm(self) -> (i32, i32) {
        match self {
            Spot::Start => (0, 0),
            Spot::ToolReception => (150, 350),
            Spot::Delivery(0) => (600, 300),
            Spot::Delivery(_) => (600, 200),
        }
    }

    /// Position in metres.
    pub fn position(self) -> (f64, f64) {
        let (x, y) = self.position_cm();
        (f64::from(x) / 100.0, f64::from(y) / 100.0)
    }

    /// Dense index used as a feature: start 0, TR 1, `D_j` is `2 + j`.
    pub fn index(self) -> u16 {
        match self {
            Spot::Start => 0,
            Spot::ToolReception => 1,
            Spot::Delivery(j) => 2 + u16::from(j),
        }
    }

    /// Inverse of [`Spot::index`].
    pub fn from_index(index: u16) -> Option<Spot> {
        match index {
            0 => Some(Spot::Start),
            1 => Some(Spot::ToolReception),
            2..=3 => Some(Spot::Delivery((index - 2) as u8)),
            _ => None,
        }
    }
}

/// Which room layout the workspace has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Layout {
    /// OTD: the tool room (0) and one work room (1).
    OneWorkRoom,
    /// STD: the tool room (0), human 0's room (1, `y > 2.5`) and human 1's room (2).
    TwoWorkRooms,
}

impl Layout {
    /// Room of a position in centimetres.
    pub fn room_of_cm(self, (x, y): (i32, i32)) -> u16 {
        if x < 350 {
            0
        } else {
            match self {
                Layout::OneWorkRoom => 1,
                Layout::TwoWorkRooms if y > 250 => 1,
                Layout::TwoWorkRooms => 2,
            }
        }
    }

    /// Room of a spot.
    pub fn room(self, spot: Spot) -> u16 {
        self.room_of_cm(spot.position_cm())
    }

    /// Number of rooms.
    pub fn rooms(self) -> u16 {
        match self {
            Layout::OneWorkRoom => 2,
            Layout::TwoWorkRooms => 3,
        }
    }
}

/// A macro-action of the Turtlebot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum MacroAction {
    /// Navigate to TR and receive tool `i` from Fetch.
    GetTool(u8),
    /// Navigate to `D_j` and let human `j` take the tool it needs.
    Deliver(u8),
}

impl MacroAction {
    /// The spot this macro-action drives to.
    pub fn goal(self) -> Spot {
        match self {
            MacroAction::GetTool(_) => Spot::ToolReception,
            MacroAction::Deliver(j) => Spot::Delivery(j),
        }
    }
}

/// Primitive steps to drive between two spots: `ceil(round(d, 2) / 0.6)`.
pub fn travel_steps(from: Spot, to: Spot) -> u16 {
    let (x0, y0) = from.position_cm();
    let (x1, y1) = to.position_cm();
    let (dx, dy) = (f64::from(x1 - x0), f64::from(y1 - y0));
    // Distance rounded to whole centimetres (= metres rounded to 2 decimals).
    let cm = (dx * dx + dy * dy).sqrt().round() as u32;
    cm.div_ceil(SPEED_CM_PER_STEP) as u16
}

/// Duration in primitive steps of `action` started at `from` at time `t` (docs/spec.md section 1).
pub fn macro_duration(layout: Layout, from: Spot, t: u16, action: MacroAction) -> u16 {
    let goal = action.goal();
    let fetch_wait = match action {
        MacroAction::GetTool(_) if t == 0 || layout.room(from) != 0 => 5,
        MacroAction::GetTool(_) => 6,
        MacroAction::Deliver(_) => 0,
    };
    let wait_at_spot = u16::from(matches!(action, MacroAction::Deliver(_)) && from == goal);
    travel_steps(from, goal) + fetch_wait + wait_at_spot
}

/// A human worker's hidden progress (the world holds it; the POMDP state sees only `stage`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Human {
    /// Current stage, `0..=stages`; at stage `k < stages` it requests `order[k]`.
    pub stage: u8,
    /// Primitive steps left in the current stage; keeps falling below zero while it waits.
    pub time_left: i16,
    /// Whether it has obtained the tool of the current stage.
    pub obtained: bool,
}

/// What a human needs and how fast it works.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct HumanSpec {
    /// Tools requested, stage by stage.
    pub order: Vec<u8>,
    /// Stage duration in primitive steps (its speed: smaller is faster).
    pub duration: i16,
}

impl HumanSpec {
    fn fresh(&self) -> Human {
        Human {
            stage: 0,
            time_left: self.duration,
            obtained: false,
        }
    }

    /// The tool requested by `human`, or `None` once it is done.
    pub fn request(&self, human: &Human) -> Option<u8> {
        self.order.get(usize::from(human.stage)).copied()
    }

    /// One primitive step of the human's own update.
    fn update(&self, human: &mut Human) {
        if usize::from(human.stage) >= self.order.len() {
            return;
        }
        human.time_left -= 1;
        if human.time_left <= 0 && human.obtained {
            human.stage += 1;
            human.time_left = self.duration;
            human.obtained = false;
        }
    }
}

/// Configuration of a workspace: tools, copies, humans and rooms.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WorkspaceConfig {
    /// Room layout (one or two work rooms).
    pub layout: Layout,
    /// Number of tool types.
    pub n_tools: usize,
    /// Copies of each tool on Fetch's table.
    pub copies: u8,
    /// The humans, human `j` served at `D_j`.
    pub humans: Vec<HumanSpec>,
}

/// The full physical state: robot, basket, table and humans (hidden timers included).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct WorldState {
    /// Where the Turtlebot is.
    pub spot: Spot,
    /// Primitive steps since the episode start.
    pub t: u16,
    /// Tools in the basket, per tool type.
    pub basket: [u8; MAX_TOOLS],
    /// Tools Fetch has handed out this episode, per tool type.
    pub handed: [u8; MAX_TOOLS],
    /// The humans' progress.
    pub humans: [Human; MAX_HUMANS],
}

impl WorldState {
    /// This state with what cannot change its future erased, for merging states in an exact
    /// search ([`crate::optimum_by`]): `t` matters to the dynamics only as `t == 0` (the first
    /// Get-Tool's shorter wait, [`macro_duration`]), so it becomes `min(t, 1)`; a human's
    /// `time_left` matters only through `<= 0` and `<= 1` and keeps falling while it waits, so
    /// it becomes `max(time_left, 0)`. Rewards, terminal flags and the keys of successors are
    /// the same for two states of the same key (tested); observations (clock features) differ,
    /// which an exact optimum with a known state does not read.
    pub fn value_key(&self) -> WorldState {
        let mut key = *self;
        key.t = key.t.min(1);
        for human in &mut key.humans {
            human.time_left = human.time_left.max(0);
        }
        key
    }
}

/// One primitive step of a macro-action, as a controller commands it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Primitive {
    /// Drive toward (or wait at) the goal of the macro-action.
    Proceed(MacroAction),
    /// The final step: arrive at the goal and act (receive the tool, or offer it).
    Arrive(MacroAction),
}

/// What one macro-action (or one primitive step of it) did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MacroOutcome {
    /// Primitive steps it took.
    pub duration: u16,
    /// Whether Fetch put a tool into the basket.
    pub handed_over: bool,
    /// Which humans received their tool.
    pub served: [bool; MAX_HUMANS],
}

impl MacroOutcome {
    /// Nothing done yet: no time, no hand-over, nobody served.
    pub const NONE: MacroOutcome = MacroOutcome {
        duration: 0,
        handed_over: false,
        served: [false; MAX_HUMANS],
    };

    /// Adds the primitive step `step` to this running total.
    pub fn absorb(&mut self, step: MacroOutcome) {
        self.duration += step.duration;
        self.handed_over |= step.handed_over;
        for (all, now) in self.served.iter_mut().zip(step.served) {
            *all |= now;
        }
    }
}

impl WorkspaceConfig {
    /// The state at an episode start: robot at the start, empty basket, full table, fresh humans.
    pub fn initial_state(&self) -> WorldState {
        let idle = Human {
            stage: 0,
            time_left: 0,
            obtained: false,
        };
        let mut humans = [idle; MAX_HUMANS];
        for (slot, spec) in humans.iter_mut().zip(&self.humans) {
            *slot = spec.fresh();
        }
        WorldState {
            spot: Spot::Start,
            t: 0,
            basket: [0; MAX_TOOLS],
            handed: [0; MAX_TOOLS],
            humans,
        }
    }

    /// Number of actions: `GetTool(0..n_tools)` then `Deliver(0..humans)`.
    pub fn num_actions(&self) -> usize {
        self.n_tools + self.humans.len()
    }

    /// The macro-action of an action index, `None` when out of range.
    pub fn macro_action(&self, action: usize) -> Option<MacroAction> {
        if action < self.n_tools {
            Some(MacroAction::GetTool(action as u8))
        } else if action < self.num_actions() {
            Some(MacroAction::Deliver((action - self.n_tools) as u8))
        } else {
            None
        }
    }

    /// Runs one macro-action to completion, primitive step by primitive step: in each step the
    /// robot acts first (on the final step: the hand-over or the delivery check), then every
    /// human updates. The same as issuing [`Self::primitive_plan`] through
    /// [`Self::primitive_step`], which is how a controller drives the simulated world.
    pub fn execute(&self, state: &mut WorldState, action: MacroAction) -> MacroOutcome {
        // On the planner's hot path: the same steps as `primitive_plan`, without the Vec.
        let duration = macro_duration(self.layout, state.spot, state.t, action);
        for _ in 1..duration {
            self.primitive_step(state, Primitive::Proceed(action));
        }
        let arrived = self.primitive_step(state, Primitive::Arrive(action));
        MacroOutcome {
            duration,
            ..arrived
        }
    }

    /// The primitive steps of `action` from `state`: `duration - 1` steps of driving or
    /// waiting, then the step that arrives and acts.
    pub fn primitive_plan(&self, state: &WorldState, action: MacroAction) -> Vec<Primitive> {
        let duration = macro_duration(self.layout, state.spot, state.t, action);
        let mut plan = vec![Primitive::Proceed(action); usize::from(duration.saturating_sub(1))];
        plan.push(Primitive::Arrive(action));
        plan
    }

    /// One primitive step: the robot acts (on [`Primitive::Arrive`]: reaches the goal, then the
    /// hand-over or the delivery check), then every human updates and time advances by one.
    pub fn primitive_step(&self, state: &mut WorldState, primitive: Primitive) -> MacroOutcome {
        let mut outcome = MacroOutcome {
            duration: 1,
            ..MacroOutcome::NONE
        };
        if let Primitive::Arrive(action) = primitive {
            state.spot = action.goal();
            match action {
                MacroAction::GetTool(i) => outcome.handed_over = self.hand_over(state, i),
                MacroAction::Deliver(j) => outcome.served[usize::from(j)] = self.deliver(state, j),
            }
        }
        for (human, spec) in state.humans.iter_mut().zip(&self.humans) {
            spec.update(human);
        }
        state.t += 1;
        outcome
    }

    fn hand_over(&self, state: &mut WorldState, tool: u8) -> bool {
        let i = usize::from(tool);
        if state.handed[i] < self.copies {
            state.handed[i] += 1;
            state.basket[i] += 1;
            true
        } else {
            false
        }
    }

    fn deliver(&self, state: &mut WorldState, j: u8) -> bool {
        let j = usize::from(j);
        let Some(spec) = self.humans.get(j) else {
            return false;
        };
        let human = &mut state.humans[j];
        let Some(tool) = spec.request(human) else {
            return false;
        };
        let tool = usize::from(tool);
        if !human.obtained && human.time_left <= 1 && state.basket[tool] > 0 {
            state.basket[tool] -= 1;
            human.obtained = true;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(layout: Layout, actions: &[MacroAction]) -> Vec<Vec<u16>> {
        let spots: Vec<(Spot, u16)> = match layout {
            Layout::OneWorkRoom => vec![
                (Spot::Start, 0),
                (Spot::ToolReception, 5),
                (Spot::Delivery(0), 5),
            ],
            Layout::TwoWorkRooms => vec![
                (Spot::Start, 0),
                (Spot::ToolReception, 5),
                (Spot::Delivery(0), 5),
                (Spot::Delivery(1), 5),
            ],
        };
        spots
            .iter()
            .map(|&(spot, t)| {
                actions
                    .iter()
                    .map(|&a| macro_duration(layout, spot, t, a))
                    .collect()
            })
            .collect()
    }

    #[test]
    fn otd_duration_table_matches_spec() {
        let actions = [MacroAction::GetTool(0), MacroAction::Deliver(0)];
        assert_eq!(
            table(Layout::OneWorkRoom, &actions),
            vec![vec![12, 12], vec![6, 8], vec![13, 1]]
        );
    }

    #[test]
    fn std_duration_table_matches_spec() {
        let actions = [
            MacroAction::GetTool(2),
            MacroAction::Deliver(0),
            MacroAction::Deliver(1),
        ];
        assert_eq!(
            table(Layout::TwoWorkRooms, &actions),
            vec![
                vec![12, 12, 11],
                vec![6, 8, 8],
                vec![13, 1, 2],
                vec![13, 2, 1]
            ]
        );
    }

    #[test]
    fn rooms_follow_coordinates() {
        assert_eq!(Layout::OneWorkRoom.room(Spot::Start), 0);
        assert_eq!(Layout::OneWorkRoom.room(Spot::ToolReception), 0);
        assert_eq!(Layout::OneWorkRoom.room(Spot::Delivery(0)), 1);
        assert_eq!(Layout::TwoWorkRooms.room(Spot::Delivery(0)), 1);
        assert_eq!(Layout::TwoWorkRooms.room(Spot::Delivery(1)), 2);
    }

    #[test]
    fn spot_index_roundtrips() {
        for spot in [
            Spot::Start,
            Spot::ToolReception,
            Spot::Delivery(0),
            Spot::Delivery(1),
        ] {
            assert_eq!(Spot::from_index(spot.index()), Some(spot));
        }
        assert_eq!(Spot::from_index(4), None);
    }

    #[test]
    fn primitive_steps_replay_execute_exactly() {
        let cfg = WorkspaceConfig {
            layout: Layout::TwoWorkRooms,
            n_tools: 3,
            copies: 2,
            humans: vec![
                HumanSpec {
                    order: vec![0, 1, 2],
                    duration: 10,
                },
                HumanSpec {
                    order: vec![0, 1, 2],
                    duration: 20,
                },
            ],
        };
        let actions = [
            MacroAction::GetTool(0),
            MacroAction::GetTool(0),
            MacroAction::Deliver(0),
            MacroAction::Deliver(1),
            MacroAction::Deliver(1),
            MacroAction::GetTool(1),
        ];
        let (mut whole, mut stepped) = (cfg.initial_state(), cfg.initial_state());
        for action in actions {
            let expected = cfg.execute(&mut whole, action);
            let plan = cfg.primitive_plan(&stepped, action);
            assert_eq!(plan.len(), usize::from(expected.duration));
            assert!(matches!(plan.last(), Some(Primitive::Arrive(_))));
            let served: Vec<[bool; MAX_HUMANS]> = plan
                .into_iter()
                .map(|p| cfg.primitive_step(&mut stepped, p).served)
                .collect();
            assert_eq!(served.last().copied(), Some(expected.served));
            assert_eq!(stepped, whole);
        }
    }

    #[test]
    fn fetch_hands_only_available_copies() {
        let cfg = WorkspaceConfig {
            layout: Layout::OneWorkRoom,
            n_tools: 3,
            copies: 1,
            humans: vec![HumanSpec {
                order: vec![0, 1, 2],
                duration: OTD_STAGE_DURATION,
            }],
        };
        let mut s = cfg.initial_state();
        assert!(cfg.execute(&mut s, MacroAction::GetTool(1)).handed_over);
        let again = cfg.execute(&mut s, MacroAction::GetTool(1));
        assert!(!again.handed_over);
        assert_eq!(again.duration, 6);
        assert_eq!(s.basket[1], 1);
    }
}
