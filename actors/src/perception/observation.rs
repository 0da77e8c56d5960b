//! The observation of each step, assembled from perception exactly as the domain's simulator
//! builds it: the room from the robot's coordinates, `w_step` per human from the depth camera,
//! `t_table` from the table camera, and the basket `t_carry` tracked from both.
//!
//! Tracking (the paper, "t_carry is calculated by keeping track of t_table and w_step"): a tool
//! that leaves the table went into the basket (Fetch hands tools only to the robot); a human
//! whose `w_step` grew took the tool of its stage from the basket. Which tool that is must be
//! known: in STD every human's order is part of the task (0, 1, 2); in OTD the order is the
//! hidden truth the robot learns, so the tool taken is known only when the basket holds a single
//! tool type, or when a basket sensor reports it ([`StepPerception::taken_tools`]). Otherwise the
//! basket is ambiguous and the step's observation is refused
//! ([`AssemblyError::AmbiguousTakenTool`]) rather than guessed.
//!
//! Guarantees: the output equals the simulator's observation for the same world state (tested
//! against `Otd`/`Speedy` `step`); a perception that contradicts the physics of a step (a count
//! that falls or jumps by more than one, an approach while the robot is not at that human's
//! delivery spot, a tool that returns to the table or leaves it while the robot is not at the
//! tool reception, a tool taken that is not in the basket) is refused with a typed error. A
//! refused step leaves the tracker unchanged, so the step can be retried with fresher perception.

use robrl_domains::workspace::{Layout, MAX_HUMANS, MAX_TOOLS, Spot, WorkspaceConfig};
use robrl_domains::{FeatureVec, Otd, SimulatedDomain, Speedy};

use super::{ConfigError, require};

/// How near (in metres) the robot must be to a spot to stand at it.
pub const AT_SPOT_TOLERANCE_M: f64 = 0.3;

/// Which observation vector the domain has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ObservationLayout {
    /// `[room, basket bit per tool, stage of the human in the work room]`.
    Otd,
    /// `[room, basket count per tool, gone per tool in the tool room, stage_0 in room 1,
    /// stage_1 in room 2]`.
    Std,
}

/// What the robot knows about a human's tool order.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum HumanOrder {
    /// The tools it takes, stage by stage.
    Known(Vec<u8>),
    /// Unknown (it is what the robot learns).
    Unknown,
}

/// A step's observation cannot be given.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssemblyError {
    /// The robot's coordinates are not finite.
    #[error("robot position ({0}, {1}) is not finite")]
    Position(f64, f64),
    /// Wrong number of humans or tools in the input.
    #[error("perception gives {got} {what}, the domain has {expected}")]
    Shape {
        /// `humans` or `tools`.
        what: &'static str,
        /// Given.
        got: usize,
        /// Expected.
        expected: usize,
    },
    /// A `w_step` fell.
    #[error("w_step of human {human} fell from {before} to {after}")]
    CountFell {
        /// The human.
        human: usize,
        /// Before this step.
        before: u32,
        /// Now.
        after: u32,
    },
    /// A `w_step` grew by more than one delivery allows, or past the last stage.
    #[error("w_step of human {human} jumped from {before} to {after}")]
    CountJumped {
        /// The human.
        human: usize,
        /// Before.
        before: u32,
        /// Now.
        after: u32,
    },
    /// A human took a tool while the robot was not at its delivery spot.
    #[error("human {human} took a tool while the robot was not at its delivery spot")]
    ApproachAwayFromSpot {
        /// The human.
        human: usize,
    },
    /// A tool came back to the table, or there are more copies than the table holds.
    #[error("tool {tool}: {after} on the table after {before}")]
    ToolReturned {
        /// The tool.
        tool: usize,
        /// Before.
        before: u8,
        /// Now.
        after: u8,
    },
    /// Tools left the table although the robot was not at the tool reception, or more than one.
    #[error(
        "{left} tools left the table in one step, the robot at the tool reception: {at_reception}"
    )]
    ImpossibleHandOver {
        /// Tools that left.
        left: u32,
        /// Whether the robot is at the tool reception.
        at_reception: bool,
    },
    /// The tool a human took is not in the basket.
    #[error("human {human} took tool {tool}, which is not in the basket")]
    TakenToolNotInBasket {
        /// The human.
        human: usize,
        /// The tool.
        tool: u8,
    },
    /// A basket sensor reports a tool the human's known order contradicts.
    #[error("human {human} was seen taking tool {seen}, its order says {expected}")]
    TakenToolContradicts {
        /// The human.
        human: usize,
        /// Reported.
        seen: u8,
        /// From the order.
        expected: u8,
    },
    /// A basket sensor reports a tool taken, the depth camera counted no approach.
    #[error("human {human} was seen taking tool {tool} but no approach was counted")]
    TakenWithoutApproach {
        /// The human.
        human: usize,
        /// Reported.
        tool: u8,
    },
    /// The tool a human took cannot be told (unknown order, several tool types in the basket).
    #[error("human {human} took one of the tools {candidates:?}: the basket is ambiguous")]
    AmbiguousTakenTool {
        /// The human.
        human: usize,
        /// The tool types in the basket.
        candidates: Vec<u8>,
    },
}

/// Perception at the end of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepPerception<'a> {
    /// The robot's coordinates in metres.
    pub robot_position_m: (f64, f64),
    /// `w_step` per human (from [`super::StepCounter::counts_through`]).
    pub w_step: &'a [u32],
    /// Copies on the table per tool (from [`super::TableReading::counts_into`]).
    pub on_table: &'a [u8],
    /// Per human, the tool a basket sensor saw it take during this step (`None`: nothing seen);
    /// empty when the robot has no such sensor. It resolves the basket when the order is unknown.
    pub taken_tools: &'a [Option<u8>],
}

/// Assembles observations and tracks the basket over an episode. Serde: its working state, for
/// an actor that must continue after a restart.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ObservationAssembler {
    kind: ObservationLayout,
    rooms: Layout,
    n_tools: usize,
    copies: u8,
    orders: Vec<HumanOrder>,
    w_step: [u32; MAX_HUMANS],
    on_table: [u8; MAX_TOOLS],
    basket: [u8; MAX_TOOLS],
}

impl ObservationAssembler {
    /// For an OTD instance (its order is not read: it is what the robot learns).
    pub fn for_otd(otd: &Otd) -> Self {
        Self::build(
            ObservationLayout::Otd,
            otd.workspace(),
            vec![HumanOrder::Unknown],
        )
    }

    /// For an STD instance (both humans' order 0, 1, 2 is part of the task).
    pub fn for_std(std: &Speedy) -> Self {
        let orders = std
            .workspace()
            .humans
            .iter()
            .map(|h| HumanOrder::Known(h.order.clone()))
            .collect();
        Self::build(ObservationLayout::Std, std.workspace(), orders)
    }

    /// For any workspace with the given observation layout and knowledge of the orders.
    pub fn new(
        kind: ObservationLayout,
        workspace: &WorkspaceConfig,
        orders: Vec<HumanOrder>,
    ) -> Result<Self, ConfigError> {
        let humans = workspace.humans.len();
        require(
            (1..=MAX_HUMANS).contains(&humans),
            "humans",
            humans,
            "must be 1..=2",
        )?;
        require(
            orders.len() == humans,
            "orders",
            orders.len(),
            "one per human",
        )?;
        require(
            (1..=MAX_TOOLS).contains(&workspace.n_tools),
            "n_tools",
            workspace.n_tools,
            "must be 1..=8",
        )?;
        let expected_humans = match kind {
            ObservationLayout::Otd => 1,
            ObservationLayout::Std => 2,
        };
        require(
            humans == expected_humans,
            "humans",
            humans,
            "does not fit the observation layout",
        )?;
        for order in &orders {
            if let HumanOrder::Known(tools) = order {
                require(
                    tools.iter().all(|&t| usize::from(t) < workspace.n_tools),
                    "orders",
                    format!("{tools:?}"),
                    "tools must be < n_tools",
                )?;
            }
        }
        Ok(Self::build(kind, workspace, orders))
    }

    fn build(
        kind: ObservationLayout,
        workspace: &WorkspaceConfig,
        orders: Vec<HumanOrder>,
    ) -> Self {
        let mut assembler = Self {
            kind,
            rooms: workspace.layout,
            n_tools: workspace.n_tools,
            copies: workspace.copies,
            orders,
            w_step: [0; MAX_HUMANS],
            on_table: [0; MAX_TOOLS],
            basket: [0; MAX_TOOLS],
        };
        assembler.reset_episode();
        assembler
    }

    /// Starts an episode: empty basket, full table, every `w_step` 0.
    pub fn reset_episode(&mut self) {
        self.w_step = [0; MAX_HUMANS];
        self.basket = [0; MAX_TOOLS];
        self.on_table = [0; MAX_TOOLS];
        self.on_table[..self.n_tools].fill(self.copies);
    }

    /// The tracked basket, per tool.
    pub fn basket(&self) -> &[u8] {
        &self.basket[..self.n_tools]
    }

    /// Stages of human `j` (its order's length; `n_tools` when unknown).
    fn stages(&self, human: usize) -> u32 {
        match &self.orders[human] {
            HumanOrder::Known(order) => order.len() as u32,
            HumanOrder::Unknown => self.n_tools as u32,
        }
    }

    /// The observation of this step; on error nothing is updated.
    pub fn assemble(&mut self, input: &StepPerception<'_>) -> Result<FeatureVec, AssemblyError> {
        let (x, y) = input.robot_position_m;
        if !x.is_finite() || !y.is_finite() {
            return Err(AssemblyError::Position(x, y));
        }
        let humans = self.orders.len();
        if input.w_step.len() != humans {
            return Err(AssemblyError::Shape {
                what: "humans",
                got: input.w_step.len(),
                expected: humans,
            });
        }
        if input.on_table.len() != self.n_tools {
            return Err(AssemblyError::Shape {
                what: "tools",
                got: input.on_table.len(),
                expected: self.n_tools,
            });
        }
        let at = |spot: Spot| {
            let (sx, sy) = spot.position();
            (x - sx).hypot(y - sy) <= AT_SPOT_TOLERANCE_M
        };
        let room = self
            .rooms
            .room_of_cm(((x * 100.0).round() as i32, (y * 100.0).round() as i32));

        let mut basket = self.basket;
        let mut left = 0u32;
        for (tool, carried) in basket.iter_mut().enumerate().take(self.n_tools) {
            let (before, after) = (self.on_table[tool], input.on_table[tool]);
            if after > before {
                return Err(AssemblyError::ToolReturned {
                    tool,
                    before,
                    after,
                });
            }
            left += u32::from(before - after);
            *carried += before - after;
        }
        let at_reception = at(Spot::ToolReception);
        if left > 1 || (left == 1 && !at_reception) {
            return Err(AssemblyError::ImpossibleHandOver { left, at_reception });
        }
        for human in 0..humans {
            let (before, after) = (self.w_step[human], input.w_step[human]);
            if after < before {
                return Err(AssemblyError::CountFell {
                    human,
                    before,
                    after,
                });
            }
            if after > before + 1 || after > self.stages(human) {
                return Err(AssemblyError::CountJumped {
                    human,
                    before,
                    after,
                });
            }
            let reported = input.taken_tools.get(human).copied().flatten();
            if after == before {
                if let Some(tool) = reported {
                    return Err(AssemblyError::TakenWithoutApproach { human, tool });
                }
                continue;
            }
            if !at(Spot::Delivery(human as u8)) {
                return Err(AssemblyError::ApproachAwayFromSpot { human });
            }
            let tool = self.taken_tool(human, before, reported, &basket)?;
            let slot = &mut basket[usize::from(tool)];
            if *slot == 0 {
                return Err(AssemblyError::TakenToolNotInBasket { human, tool });
            }
            *slot -= 1;
        }

        let obs = self.observation(room, &basket, input);
        self.basket = basket;
        self.w_step[..humans].copy_from_slice(input.w_step);
        self.on_table[..self.n_tools].copy_from_slice(input.on_table);
        Ok(obs)
    }

    /// The tool human `human` took at stage `stage`: from its known order, else from a basket
    /// sensor's report, else the single tool type in the basket.
    fn taken_tool(
        &self,
        human: usize,
        stage: u32,
        reported: Option<u8>,
        basket: &[u8; MAX_TOOLS],
    ) -> Result<u8, AssemblyError> {
        if let HumanOrder::Known(order) = &self.orders[human] {
            let expected =
                order
                    .get(stage as usize)
                    .copied()
                    .ok_or(AssemblyError::CountJumped {
                        human,
                        before: stage,
                        after: stage + 1,
                    })?;
            return match reported {
                Some(seen) if seen != expected => Err(AssemblyError::TakenToolContradicts {
                    human,
                    seen,
                    expected,
                }),
                _ => Ok(expected),
            };
        }
        if let Some(seen) = reported {
            return Ok(seen);
        }
        let candidates: Vec<u8> = (0..self.n_tools as u8)
            .filter(|&t| basket[usize::from(t)] > 0)
            .collect();
        match candidates.as_slice() {
            [tool] => Ok(*tool),
            _ => Err(AssemblyError::AmbiguousTakenTool { human, candidates }),
        }
    }

    fn observation(
        &self,
        room: u16,
        basket: &[u8; MAX_TOOLS],
        input: &StepPerception<'_>,
    ) -> FeatureVec {
        let n = self.n_tools;
        let stage = |human: usize| input.w_step[human] as u16;
        match self.kind {
            ObservationLayout::Otd => {
                let mut obs = FeatureVec::zeros(n + 2);
                obs.set(0, room);
                for (tool, &carried) in basket.iter().enumerate().take(n) {
                    obs.set(1 + tool, u16::from(carried));
                }
                if room == 1 {
                    obs.set(n + 1, stage(0));
                }
                obs
            }
            ObservationLayout::Std => {
                let mut obs = FeatureVec::zeros(2 * n + 3);
                obs.set(0, room);
                for (tool, &carried) in basket.iter().enumerate().take(n) {
                    obs.set(1 + tool, u16::from(carried));
                    if room == 0 {
                        obs.set(1 + n + tool, u16::from(input.on_table[tool] == 0));
                    }
                }
                match room {
                    1 => obs.set(2 * n + 1, stage(0)),
                    2 => obs.set(2 * n + 2, stage(1)),
                    _ => {}
                }
                obs
            }
        }
    }
}

#[cfg(test)]
mod tests;
