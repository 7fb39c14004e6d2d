//! The first round from the mission's clauses: each clause's noun phrases grounded in map
//! nodes (objects preferred for inspections, regions for surveys and posts), turned into the
//! subtasks its action asks for, ordered as the clauses are; what grounds in nothing is said.

use behaviors::{BehaviorCall, Capability, RobotSelector};
use semantic_map::{NodeKind, SemanticMap};

use super::understand::{Action, Clause, Phrase};
use super::{
    Draft, RoundInput, Similarity, carrier, compass_region, ground, push, selector_for,
    spread_regions, stem, words,
};
use crate::team::TeamMember;

/// Least score of a phrase and a node for the phrase to name the node.
const GROUND_MIN: f64 = 0.5;

/// The nodes one phrase names: the best-scoring objects and regions (ties kept, up to 3).
#[derive(Debug, Default, Clone)]
struct Named {
    objects: Vec<String>,
    object_score: f64,
    regions: Vec<String>,
    region_score: f64,
}

impl Named {
    fn is_empty(&self) -> bool {
        self.objects.is_empty() && self.regions.is_empty()
    }
}

fn name_phrase(phrase: &str, map: &SemanticMap, scorer: &dyn Similarity) -> Named {
    let top = |kind: NodeKind| -> (Vec<String>, f64) {
        let scored = ground(phrase, map, scorer, Some(kind));
        let Some(best) = scored.first().map(|(_, s)| *s).filter(|s| *s >= GROUND_MIN) else {
            return (Vec::new(), 0.0);
        };
        let ties = scored
            .into_iter()
            .filter(|(_, s)| (s - best).abs() < 1e-9)
            .take(3)
            .map(|(n, _)| n)
            .collect();
        (ties, best)
    };
    let (objects, object_score) = top(NodeKind::Object);
    let (regions, region_score) = top(NodeKind::Region);
    Named {
        objects,
        object_score,
        regions,
        region_score,
    }
}

/// What a clause is about, once grounded.
#[derive(Debug, Default, Clone)]
struct Targets {
    objects: Vec<String>,
    regions: Vec<String>,
}

impl Targets {
    fn is_empty(&self) -> bool {
        self.objects.is_empty() && self.regions.is_empty()
    }

    fn add(&mut self, n: &Named, prefer: NodeKind) {
        let objects_first = match prefer {
            NodeKind::Object => n.object_score + 1e-9 >= n.region_score,
            NodeKind::Region => n.object_score > n.region_score + 1e-9,
        };
        let (list, names) = if objects_first && !n.objects.is_empty() || n.regions.is_empty() {
            (&mut self.objects, &n.objects)
        } else {
            (&mut self.regions, &n.regions)
        };
        for name in names {
            if !list.contains(name) {
                list.push(name.clone());
            }
        }
    }
}

/// The phrases a clause's action is about first: its first phrase and those joined to it
/// by "and", "or" or a comma (the same preposition); the others qualify them ("in the yard",
/// "for a leak").
fn head_phrases(c: &Clause) -> (Vec<&Phrase>, Vec<&Phrase>) {
    let Some(first) = c.phrases.first() else {
        return (Vec::new(), Vec::new());
    };
    let n = c
        .phrases
        .iter()
        .take_while(|p| p.prep == first.prep)
        .count();
    (
        c.phrases[..n].iter().collect(),
        c.phrases[n..].iter().collect(),
    )
}

/// The clause reading state: what earlier clauses were about (pronouns refer to it).
struct Reading {
    /// Targets of the context clauses (the situation the mission states).
    context: Targets,
    /// Targets of the last clause that had some.
    previous: Targets,
    /// Task indices of each clause (for "then").
    clause_tasks: Vec<Vec<usize>>,
}

/// Plans the first round from the mission's clauses.
pub(super) fn plan_clauses(cx: &RoundInput, d: &mut Draft) {
    let mut r = Reading {
        context: Targets::default(),
        previous: Targets::default(),
        clause_tasks: Vec::new(),
    };
    // The situation first: pronouns and requests without a target of their own refer to it.
    for c in cx.clauses.iter().filter(|c| c.action == Action::Context) {
        for p in c.phrases.iter().filter(|p| !p.pronoun && !p.spatial) {
            let named = name_phrase(&p.text, cx.map, cx.scorer);
            r.context.add(&named, NodeKind::Object);
        }
    }
    let acting = cx.clauses.iter().any(|c| c.action != Action::Context);
    for c in &cx.clauses {
        let mut own: Vec<usize> = Vec::new();
        let action = if c.action == Action::Context && !acting {
            // A mission that only states a situation asks to look at it.
            Action::Inspect
        } else {
            c.action
        };
        if c.action != Action::Context || !acting {
            clause_tasks(cx, d, &mut r, c, action, &mut own);
        }
        // Order: "then", "after that", "once …,": this clause's tasks wait for the last
        // clause before it that planned tasks.
        if c.after_previous
            && let Some(prior) = r.clause_tasks.iter().rev().find(|t| !t.is_empty())
        {
            for &p in prior {
                for &t in &own {
                    if p != t && !d.deps.contains(&(p, t)) && !d.deps.contains(&(t, p)) {
                        d.deps.push((p, t));
                    }
                }
            }
        }
        r.clause_tasks.push(own);
    }
    d.clause_tasks = r.clause_tasks;
}

/// What one clause refers to: the nodes its phrases ground in, the phrases that ground in
/// nothing, and whether it has a spatial phrase ("the area", "the north").
struct Referents {
    targets: Targets,
    unresolved: Vec<String>,
    spatial: bool,
}

/// Grounds the clause's phrases for `action`: the head phrases (every phrase for a post or
/// relay, the places for a delivery), then the qualifiers when the head names nothing, then
/// what came before (a pronoun, or a request without a target: "Report what is going on").
fn referents(cx: &RoundInput, r: &Reading, c: &Clause, action: Action) -> Referents {
    let (head, rest) = head_phrases(c);
    let prefer = match action {
        Action::Inspect | Action::Find | Action::Pickup | Action::Context => NodeKind::Object,
        _ => NodeKind::Region,
    };
    let mut targets = Targets::default();
    let mut unresolved: Vec<String> = Vec::new();
    let ground_into = |ps: &[&Phrase], targets: &mut Targets, unresolved: &mut Vec<String>| {
        for p in ps {
            if p.pronoun || p.spatial {
                continue;
            }
            let named = name_phrase(&p.text, cx.map, cx.scorer);
            if named.is_empty() {
                unresolved.push(p.text.clone());
            } else {
                targets.add(&named, prefer);
            }
        }
    };
    let (head_for_action, place_phrases): (Vec<&Phrase>, Vec<&Phrase>) = match action {
        // A post, a relay, a delivery: the place may be any phrase ("block the front gate",
        // "go to the office", "bring the kit to it").
        Action::Navigate | Action::Relay => (c.phrases.iter().collect(), Vec::new()),
        Action::Deliver => (
            Vec::new(),
            c.phrases.iter().filter(|p| p.prep.is_some()).collect(),
        ),
        _ => (head.clone(), rest.clone()),
    };
    let mentioned = || head_for_action.iter().chain(place_phrases.iter());
    let pronoun = mentioned().any(|p| p.pronoun);
    let spatial = mentioned().any(|p| p.spatial);
    ground_into(&head_for_action, &mut targets, &mut unresolved);
    if action == Action::Deliver {
        ground_into(&place_phrases, &mut targets, &mut unresolved);
    }
    // The head names nothing: its qualifiers ("the leak at the tank").
    if targets.is_empty() && !matches!(action, Action::Deliver) {
        let mut q = Targets::default();
        let mut ignore = Vec::new();
        ground_into(&rest, &mut q, &mut ignore);
        if !q.objects.is_empty() && prefer == NodeKind::Object {
            targets = q;
        }
    }
    // "the area" alone (no count, no compass word) is the situation's place.
    let plain_spatial = spatial && c.count.is_none() && c.compass().is_empty();
    let refers_back = targets.is_empty() && (pronoun || !spatial || plain_spatial);
    if refers_back {
        let earlier = if !r.previous.is_empty() && pronoun {
            r.previous.clone()
        } else if !r.context.is_empty() {
            r.context.clone()
        } else {
            r.previous.clone()
        };
        if !earlier.is_empty() {
            targets = earlier;
            unresolved.clear();
        }
    }
    Referents {
        targets,
        unresolved,
        spatial,
    }
}

/// One clause being planned, with what each action's subtasks need.
struct ClausePlan<'a, 'm> {
    cx: &'a RoundInput<'m>,
    c: &'a Clause,
    action: Action,
    /// The robot the clause names ("have spot_1 look at …").
    robot: Option<&'a TeamMember>,
    selector: RobotSelector,
    /// The clause and its action, as the grounding notes quote it.
    what: String,
    query: String,
}

impl ClausePlan<'_, '_> {
    /// The robot to map `region`: the named one, else a rugged robot for rough ground when
    /// not every ground robot is rugged (one without a camera first: the cameras stay free for
    /// inspections).
    fn mapper_for(&self, region: &str) -> RobotSelector {
        if self.selector != RobotSelector::Any || !super::rough_region(self.cx.map, region) {
            return self.selector.clone();
        }
        let mut rugged: Vec<&TeamMember> = self
            .cx
            .ugvs
            .iter()
            .copied()
            .filter(|m| m.robot.has(&Capability::RoughTerrain))
            .collect();
        rugged.sort_by_key(|m| m.robot.has(&Capability::Camera));
        match rugged.first() {
            Some(one) if rugged.len() < self.cx.ugvs.len() => selector_for(one, self.cx.team),
            _ => RobotSelector::Any,
        }
    }

    /// The carrier for a delivery or a pickup: the named robot, else the team's carrier.
    /// Without one, notes `missing` as what the clause could not get.
    fn carrier(&self, d: &mut Draft, missing: &str) -> Option<&TeamMember> {
        let found = self.robot.or_else(|| carrier(self.cx.team));
        if found.is_none() {
            d.unresolved.push(format!("{}: {missing}", self.what));
        }
        found
    }

    /// Notes that the clause waits for the UAV's findings; `true` when it does.
    fn waits_for_uav(&self, d: &mut Draft) -> bool {
        if self.c.about_uav_findings() {
            let what = &self.what;
            d.grounding
                .push(format!("{what}: waits for what the UAV discovers"));
            return true;
        }
        false
    }
}

/// One clause's subtasks; the clause's targets become what later pronouns refer to.
fn clause_tasks(
    cx: &RoundInput,
    d: &mut Draft,
    r: &mut Reading,
    c: &Clause,
    action: Action,
    own: &mut Vec<usize>,
) {
    let robot = c.robot.as_deref().and_then(|w| cx.named_robot(w));
    let selector = robot
        .map(|m| selector_for(m, cx.team))
        .unwrap_or(RobotSelector::Any);
    let Referents {
        targets,
        unresolved,
        spatial,
    } = referents(cx, r, c, action);
    let p = ClausePlan {
        cx,
        c,
        action,
        robot,
        selector,
        what: format!("\"{}\" ({})", c.text, action.as_str()),
        query: query(cx, Some(c)),
    };
    let planned = match action {
        Action::Inspect | Action::Find | Action::Context => {
            inspect_tasks(&p, d, &targets, &unresolved, spatial, own)
        }
        Action::Survey | Action::Fly => survey_tasks(&p, d, &targets, &unresolved, own),
        Action::Navigate => navigate_task(&p, d, &targets, &unresolved, own),
        Action::Relay => {
            relay(cx, d, r, c, &targets, own, &p.what);
            true
        }
        Action::Deliver => deliver_task(&p, d, r, &targets, own),
        Action::Pickup => pickup_task(&p, d, &targets, &unresolved, own),
    };
    if planned && !targets.is_empty() {
        r.previous = targets;
    }
}

/// Inspections of the target objects; looking at a place is mapping it; a search spreads
/// out. `false` when the clause waits for the UAV.
fn inspect_tasks(
    p: &ClausePlan,
    d: &mut Draft,
    targets: &Targets,
    unresolved: &[String],
    spatial: bool,
    own: &mut Vec<usize>,
) -> bool {
    if p.waits_for_uav(d) {
        return false;
    }
    let what = &p.what;
    for o in &targets.objects {
        let call = BehaviorCall::UgvInspect {
            object_node: o.clone(),
            query: p.query.clone(),
            ugv_type: p.selector.clone(),
        };
        let i = push(&mut d.tasks, call);
        if !d.entity_objects.contains(o) {
            d.entity_objects.push(o.clone());
        }
        if let Some(e) = d.enabling
            && e != i
            && !d.deps.contains(&(e, i))
        {
            d.deps.push((e, i));
        }
        own.push(i);
        d.grounding.push(format!("{what} → {o}"));
    }
    if targets.objects.is_empty() {
        for reg in &targets.regions {
            let call = BehaviorCall::UgvMapRegion {
                region_node: reg.clone(),
                ugv_type: p.mapper_for(reg),
            };
            own.push(push(&mut d.tasks, call));
            d.grounding.push(format!("{what} → region {reg}"));
        }
    }
    if targets.is_empty() {
        if p.action == Action::Find || spatial {
            spread(p.cx, d, p.c, own);
        } else {
            say_unresolved(d, what, unresolved, p.c);
        }
    }
    true
}

/// Maps of the target regions (and of the regions that see the target objects), from the
/// air when the clause flies or looks from above and the team has a UAV; a survey of nothing
/// named spreads out. `false` when the clause waits for the UAV or spread out.
fn survey_tasks(
    p: &ClausePlan,
    d: &mut Draft,
    targets: &Targets,
    unresolved: &[String],
    own: &mut Vec<usize>,
) -> bool {
    if p.waits_for_uav(d) {
        return false;
    }
    let (cx, c) = (p.cx, p.c);
    let mut regions = targets.regions.clone();
    for o in &targets.objects {
        if let Some(reg) = seeing(cx.map, o)
            && !regions.contains(&reg)
        {
            regions.push(reg);
        }
    }
    if regions.is_empty() {
        if let Some(reg) = compass_region(cx.map, &c.compass())
            .filter(|_| c.count.is_none() && p.action == Action::Fly)
        {
            regions.push(reg);
        } else if p.action == Action::Survey || cx.uav.is_none() {
            spread(cx, d, c, own);
            return false;
        }
    }
    let fly = p.action == Action::Fly || c.from_above();
    for reg in regions {
        let call = if fly && cx.uav.is_some() {
            BehaviorCall::UavMap {
                region_node: reg.clone(),
            }
        } else {
            BehaviorCall::UgvMapRegion {
                region_node: reg.clone(),
                ugv_type: p.mapper_for(&reg),
            }
        };
        d.grounding.push(format!("{} → {call}", p.what));
        own.push(push(&mut d.tasks, call));
    }
    if own.is_empty() {
        say_unresolved(d, &p.what, unresolved, c);
    }
    true
}

/// A post: the named robot (or any) goes to the target region, the region that sees the
/// target object, or the region the compass words point to.
fn navigate_task(
    p: &ClausePlan,
    d: &mut Draft,
    targets: &Targets,
    unresolved: &[String],
    own: &mut Vec<usize>,
) -> bool {
    let map = p.cx.map;
    let region = targets
        .regions
        .first()
        .cloned()
        .or_else(|| targets.objects.first().and_then(|o| seeing(map, o)))
        .or_else(|| compass_region(map, &p.c.compass()));
    match region {
        Some(reg) => {
            let call = BehaviorCall::UgvNavigate {
                region_node: reg.clone(),
                ugv_type: p.selector.clone(),
            };
            let i = push(&mut d.tasks, call);
            if !d.posts.contains(&i) {
                d.posts.push(i);
            }
            own.push(i);
            d.grounding.push(format!("{} → {reg}", p.what));
        }
        None => say_unresolved(d, &p.what, unresolved, p.c),
    }
    true
}

/// The carrier drives to the one destination (after its inspection, when one is planned);
/// with several candidates or none yet, it waits for the finding. `false` without a carrier.
fn deliver_task(
    p: &ClausePlan,
    d: &mut Draft,
    r: &Reading,
    targets: &Targets,
    own: &mut Vec<usize>,
) -> bool {
    let what = &p.what;
    let Some(carrier) = p.carrier(d, "no robot of the team carries anything") else {
        return false;
    };
    let mut destinations = targets.objects.clone();
    if destinations.is_empty() && targets.regions.is_empty() {
        destinations = r.previous.objects.clone();
    }
    let region = match (destinations.as_slice(), targets.regions.first()) {
        ([one], _) => seeing(p.cx.map, one).map(|reg| (reg, Some(one.clone()))),
        ([], Some(reg)) => Some((reg.clone(), None)),
        _ => None,
    };
    let name = &carrier.robot.name;
    match region {
        Some((reg, object)) => {
            let call = BehaviorCall::UgvNavigate {
                region_node: reg.clone(),
                ugv_type: selector_for(carrier, p.cx.team),
            };
            let i = push(&mut d.tasks, call);
            if let Some(o) = &object
                && let Some(at) = d
                    .tasks
                    .iter()
                    .position(|t| t.name() == "ugv_inspect" && t.target_node() == Some(o.as_str()))
                && at != i
            {
                d.deps.push((at, i));
            }
            own.push(i);
            d.grounding
                .push(format!("{what}: {name} carries it to {reg}"));
        }
        None if destinations.len() > 1 => d.grounding.push(format!(
            "{what}: {name} carries it once it is known which of {} it is",
            destinations.join(", ")
        )),
        None => d.grounding.push(format!(
            "{what}: {name} carries it once what the mission is after is found"
        )),
    }
    true
}

/// The carrier drives to the region that sees the object to collect. `false` without a
/// carrier.
fn pickup_task(
    p: &ClausePlan,
    d: &mut Draft,
    targets: &Targets,
    unresolved: &[String],
    own: &mut Vec<usize>,
) -> bool {
    let what = &p.what;
    let Some(carrier) = p.carrier(d, "no robot of the team can carry it") else {
        return false;
    };
    match targets
        .objects
        .first()
        .and_then(|o| seeing(p.cx.map, o).map(|reg| (o, reg)))
    {
        Some((o, reg)) => {
            let call = BehaviorCall::UgvNavigate {
                region_node: reg.clone(),
                ugv_type: selector_for(carrier, p.cx.team),
            };
            own.push(push(&mut d.tasks, call));
            d.grounding.push(format!(
                "{what}: {} collects {o} at {reg}",
                carrier.robot.name
            ));
        }
        None => say_unresolved(d, what, unresolved, p.c),
    }
    true
}

/// Says what a clause named that no node matches.
fn say_unresolved(d: &mut Draft, what: &str, unresolved: &[String], c: &Clause) {
    let named: Vec<String> = if unresolved.is_empty() {
        c.phrases
            .iter()
            .filter(|p| !p.text.is_empty())
            .map(|p| p.text.clone())
            .collect()
    } else {
        unresolved.to_vec()
    };
    d.unresolved.push(if named.is_empty() {
        format!("{what}: it names nothing to go to or look at")
    } else {
        format!(
            "{what}: nothing in the map matches {}",
            named
                .iter()
                .map(|n| format!("\"{n}\""))
                .collect::<Vec<_>>()
                .join(", ")
        )
    });
}

/// The first region that sees an object.
pub(super) fn seeing(map: &SemanticMap, object: &str) -> Option<String> {
    map.regions_seeing(object)
        .ok()
        .and_then(|r| r.first().map(|n| n.name.clone()))
}

/// A relay: the radio robot with the longest stated range to a region between the places
/// the clause (or the situation) names — the region nearest their centre, or halfway from
/// the start for one place reached "to"; at the place for "at"; at the compass region the
/// clause names; else the region nearest the centre of the map.
fn relay(
    cx: &RoundInput,
    d: &mut Draft,
    r: &Reading,
    c: &Clause,
    targets: &Targets,
    own: &mut Vec<usize>,
    what: &str,
) {
    let named = c.robot.as_deref().and_then(|w| cx.named_robot(w));
    let radio = named.or_else(|| {
        cx.team
            .iter()
            .filter(|m| m.robot.platform.is_ground() && m.robot.has(&Capability::Radio))
            .fold(None::<&TeamMember>, |best, m| match best {
                Some(b) if b.radio_range_m.unwrap_or(0.0) >= m.radio_range_m.unwrap_or(0.0) => {
                    Some(b)
                }
                _ => Some(m),
            })
    });
    let Some(radio) = radio.or_else(|| cx.ugvs.first().copied()) else {
        d.unresolved
            .push(format!("{what}: no ground robot to relay"));
        return;
    };
    let own_places = !targets.is_empty();
    let compass = c.compass();
    let places = if own_places {
        targets.clone()
    } else if !compass.is_empty() {
        Targets::default()
    } else {
        r.context.clone()
    };
    let at = c
        .phrases
        .iter()
        .any(|p| matches!(p.prep.as_deref(), Some("at" | "in" | "on" | "by")) && !p.spatial);
    let positions: Vec<semantic_map::Position> = places
        .objects
        .iter()
        .chain(places.regions.iter())
        .filter_map(|n| cx.map.node(n).map(|n| n.position))
        .collect();
    let start = cx.map.init_location();
    let nearest_to = |x: f64, y: f64| -> Option<String> {
        cx.map
            .regions()
            .filter(|reg| Some(reg.name.as_str()) != start)
            .min_by(|a, b| {
                let d = |n: &semantic_map::Node| (n.position.x - x).hypot(n.position.y - y);
                d(a).total_cmp(&d(b))
            })
            .map(|n| n.name.clone())
    };
    let target = match positions.as_slice() {
        [] => compass_region(cx.map, &compass).or_else(|| compass_region(cx.map, &["central"])),
        [_] if at && own_places => places
            .regions
            .first()
            .cloned()
            .or_else(|| places.objects.first().and_then(|o| seeing(cx.map, o))),
        [p] => {
            let s = start
                .and_then(|s| cx.map.node(s))
                .map(|n| n.position)
                .unwrap_or(*p);
            nearest_to((p.x + s.x) / 2.0, (p.y + s.y) / 2.0)
        }
        ps => {
            let n = ps.len() as f64;
            let (x, y) = ps
                .iter()
                .fold((0.0, 0.0), |(x, y), p| (x + p.x / n, y + p.y / n));
            nearest_to(x, y)
        }
    };
    let Some(target) = target else {
        d.unresolved
            .push(format!("{what}: no region to relay from"));
        return;
    };
    let i = push(
        &mut d.tasks,
        BehaviorCall::UgvNavigate {
            region_node: target.clone(),
            ugv_type: selector_for(radio, cx.team),
        },
    );
    d.enabling = Some(i);
    if !d.posts.contains(&i) {
        d.posts.push(i);
    }
    own.push(i);
    d.grounding.push(format!(
        "{what}: {} (radio) relays from {target}",
        radio.robot.name
    ));
}

/// A search where nothing the clause names is in the map: the UAV maps the farthest region
/// when the team has one, each ground robot (or as many as the clause counts) a different
/// region, farthest-first from the start (northernmost first for "north"); rough regions only
/// with a rugged robot.
fn spread(cx: &RoundInput, d: &mut Draft, c: &Clause, own: &mut Vec<usize>) {
    let wanted = c.count.unwrap_or(cx.ugvs.len()).max(1);
    let targeted: Vec<String> = d
        .tasks
        .iter()
        .filter_map(|t| t.target_node().map(str::to_string))
        .collect();
    let rough_ok = cx
        .ugvs
        .iter()
        .any(|m| m.robot.has(&Capability::RoughTerrain));
    let north = c.compass().contains(&"north");
    let regions: Vec<String> = spread_regions(cx.map, wanted + targeted.len() + 1, north, rough_ok)
        .into_iter()
        .filter(|r| !targeted.contains(r))
        .collect();
    if cx.uav.is_some()
        && !d.tasks.iter().any(|t| t.name().starts_with("uav"))
        && let Some(far) = regions.first()
        && c.action != Action::Inspect
    {
        own.push(push(
            &mut d.tasks,
            BehaviorCall::UavMap {
                region_node: far.clone(),
            },
        ));
    }
    let selector = c
        .robot
        .as_deref()
        .and_then(|w| cx.named_robot(w))
        .map(|m| selector_for(m, cx.team));
    for region in regions.iter().take(wanted.min(cx.ugvs.len().max(1))) {
        let rough = super::rough_region(cx.map, region);
        let ugv_type = match (&selector, rough) {
            (Some(s), _) => s.clone(),
            (None, true) => cx
                .ugvs
                .iter()
                .find(|m| m.robot.has(&Capability::RoughTerrain))
                .map(|m| selector_for(m, cx.team))
                .unwrap_or(RobotSelector::Any),
            (None, false) => RobotSelector::Any,
        };
        own.push(push(
            &mut d.tasks,
            BehaviorCall::UgvMapRegion {
                region_node: region.clone(),
                ugv_type,
            },
        ));
    }
    d.grounding.push(format!(
        "\"{}\" ({}): nothing it names is in the map; searching {}",
        c.text,
        c.action.as_str(),
        regions.join(", ")
    ));
}

/// The inspection query: the clause's own words, with the situation the mission states and
/// the object's condition ("Check the fuel tank for a leak; Workers smelled diesel near the
/// loading dock; describe its condition").
pub(super) fn query(cx: &RoundInput, c: Option<&Clause>) -> String {
    let own = c
        .map(|c| c.text.clone())
        .or_else(|| {
            cx.clauses
                .iter()
                .find(|c| matches!(c.action, Action::Inspect | Action::Find))
                .map(|c| c.text.clone())
        })
        .unwrap_or_default();
    let mut q = own.clone();
    if !cx.context.is_empty() && !own.contains(&cx.context) {
        if !q.is_empty() {
            q.push_str("; ");
        }
        q.push_str(&cx.context);
    }
    let q: String = q
        .chars()
        .filter(|c| !matches!(c, '\'' | '"' | '\\' | '’'))
        .collect();
    let q = q.split_whitespace().collect::<Vec<_>>().join(" ");
    // Whatever the mission asks, the object's condition is part of the answer.
    if q.is_empty() {
        "describe its condition and anything unusual".to_string()
    } else {
        format!("{q}; describe its condition")
    }
}

/// What the mission is after that may appear in the map later: the phrases of its context,
/// find and inspection clauses (an ambulance, a chemical spill, a missing person), except
/// those the plan already covers — the object a phrase names is a planned target, or a
/// prior-map object seen from a planned region ("the docks" once their quay is surveyed).
pub(super) fn sought(cx: &RoundInput) -> Vec<String> {
    let planned = |node: &str| {
        let quoted = format!("'{node}'");
        cx.state.planned.iter().any(|p| p.contains(&quoted))
    };
    let covered = |name: &str| {
        planned(name)
            || cx.map.node(name).is_some_and(|n| n.robot.is_none())
                && cx
                    .map
                    .regions_seeing(name)
                    .is_ok_and(|rs| rs.iter().any(|r| planned(&r.name)))
    };
    let mut out: Vec<String> = Vec::new();
    for c in &cx.clauses {
        if matches!(
            c.action,
            Action::Navigate | Action::Relay | Action::Pickup | Action::Deliver
        ) {
            continue;
        }
        for p in c.phrases.iter().filter(|p| !p.pronoun && !p.spatial) {
            if words(&p.text).is_empty() || out.contains(&p.text) {
                continue;
            }
            // Objects only: a region's description grows with what robots saw from it.
            let named = name_phrase(&p.text, cx.map, cx.scorer);
            if !named.objects.iter().any(|o| covered(o)) {
                out.push(p.text.clone());
            }
        }
    }
    out
}

/// Whether a phrase names an object: its head noun (the last word before any "of") is the
/// head noun of the object's label ("the chemical barrel", "a barrel" name a `chemical
/// barrel`; "missing person" names a `person`; "the back of the factory building" names no
/// `building`).
pub(super) fn names_object(phrase: &str, object: &semantic_map::Node) -> bool {
    let head = |t: &str| {
        let t = t.to_lowercase();
        let before_of = t.split(" of ").next().unwrap_or("").to_string();
        before_of
            .split(|c: char| !c.is_alphanumeric())
            .rfind(|w| !w.is_empty())
            .map(stem)
    };
    match (head(phrase), head(&object.label)) {
        (Some(a), Some(b)) => a == b,
        _ => false,
    }
}

/// Whether a phrase and an object's label share at least half of the longer one's words
/// ("a chemical spill" and a `chemical barrel`; "the back of the factory building" and a
/// `building` do not).
pub(super) fn overlaps(phrase: &str, object: &semantic_map::Node) -> bool {
    let (a, b) = (words(phrase), words(&object.label));
    let shared = a.intersection(&b).count();
    shared > 0 && 2 * shared >= a.len().max(b.len())
}
