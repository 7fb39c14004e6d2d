//! Team specifications of the paper's missions read into robots.

use basestation::team::parse_team;
use behaviors::{Capability, Platform};

#[test]
fn triage_team() {
    let team = parse_team("You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.").unwrap();
    let names: Vec<_> = team.iter().map(|m| m.robot.name.as_str()).collect();
    assert_eq!(names, ["spot_1", "husky_1", "jackal_1", "uav_1"]);
    let jackal = &team[2];
    assert!(jackal.robot.has(&Capability::Radio));
    assert!(jackal.radio_range_m.unwrap() >= 100.0);
    assert!(!team[0].robot.has(&Capability::Radio));
    assert_eq!(team[3].robot.platform, Platform::Uav);
}

#[test]
fn named_warthogs_with_a_slow_carrier() {
    let team = parse_team("You have two clearpath warthog robots named warty and wanda. warty is carrying a heavy care package and hence moves slower than wanda.").unwrap();
    assert_eq!(team.len(), 2);
    assert_eq!(team[0].robot.name, "warty");
    assert_eq!(team[1].robot.name, "wanda");
    assert!(team[0].speed() < team[1].speed());
    assert_eq!(team[0].carries, ["care package"]);
    assert!(team[1].carries.is_empty());
}

#[test]
fn numbered_warthogs_with_capabilities_and_radio_range() {
    let team = parse_team("Warthog (x3). Warthog 1 is equipped with a containment device to capture any harmful chemicals. Warthog 3 is equipped with a communication radio capable of communicating within a 30 meter radius.").unwrap();
    assert_eq!(team.len(), 3);
    assert_eq!(team[0].carries, ["containment device"]);
    assert_eq!(team[2].radio_range_m, Some(30.0));
    assert!(!team[1].robot.has(&Capability::Radio));
    let only_one = parse_team("Warthog (x2). Only one of them is equipped with a capable front-end system for object detection and scene understanding.").unwrap();
    assert!(only_one[0].robot.has(&Capability::Camera));
    assert!(!only_one[1].robot.has(&Capability::Camera));
    let all = parse_team("Warthog (x3). All three are equipped with radio relays and can communicate with each other. Warthog 3's radio device is of a much higher capacity and can communicate farther than Warthog 1's or Warthog 2's.").unwrap();
    assert!(all.iter().all(|m| m.robot.has(&Capability::Radio)));
    assert!(all[2].radio_range_m.unwrap() > all[0].radio_range_m.unwrap_or(0.0));
}

#[test]
fn real_mission_teams() {
    let team = parse_team("Husky, Spot, Jackal. The Spot is the fastest robot on the team, the Husky can traverse rugged terrain, while the Jackal carries a containment packages.").unwrap();
    assert_eq!(
        team.iter()
            .map(|m| m.robot.name.as_str())
            .collect::<Vec<_>>(),
        ["husky_1", "spot_1", "jackal_1"]
    );
    assert!(team[1].speed_factor > 1.0);
    assert!(team[2].robot.has(&Capability::Payload));
    let two = parse_team("Jackal (x2). One jackal has a larger payload capacity.").unwrap();
    assert!(two[0].robot.has(&Capability::Payload) && !two[1].robot.has(&Capability::Payload));
    let mixed = parse_team("Jackal (x2), Spot").unwrap();
    assert_eq!(mixed.len(), 3);
    assert!(parse_team("a bicycle and a boat").is_err());
}

#[test]
fn robot_names_are_robots() {
    let team = parse_team("jackal_1 carries a long-range radio. spot_1 has a camera.").unwrap();
    let names: Vec<_> = team.iter().map(|m| m.robot.name.as_str()).collect();
    assert_eq!(names, ["jackal_1", "spot_1"]);
    assert!(team[0].robot.has(&Capability::Radio));
    assert!(team[0].radio_range_m.unwrap() >= 100.0);
    // Carrying a radio is not a payload.
    assert!(!team[0].robot.has(&Capability::Payload));
    assert!(team[0].carries.is_empty());
    assert!(team[1].robot.has(&Capability::Camera));
    assert!(!team[1].robot.has(&Capability::Radio));
    // A roster's own robots are not listed twice when the text names them.
    let two = parse_team("Jackal (x2). jackal_2 has a radio.").unwrap();
    assert_eq!(two.len(), 2);
    assert!(two[1].robot.has(&Capability::Radio) && !two[0].robot.has(&Capability::Radio));
}

#[test]
fn negations_take_capabilities_away() {
    let team =
        parse_team("Husky, Jackal. The Husky has no radio. The Jackal has a radio.").unwrap();
    assert!(!team[0].robot.has(&Capability::Radio));
    assert!(team[1].robot.has(&Capability::Radio));
    let team = parse_team("Jackal (x2). jackal_2 does not have a camera.").unwrap();
    assert!(team[0].robot.has(&Capability::Camera));
    assert!(!team[1].robot.has(&Capability::Camera));
    let team = parse_team("Warthog (x2). warthog_1 cannot traverse rough terrain.").unwrap();
    assert!(!team[0].robot.has(&Capability::RoughTerrain));
    assert!(team[1].robot.has(&Capability::RoughTerrain));
}

#[test]
fn counts_in_words() {
    let team = parse_team("Three Spots and a Husky.").unwrap();
    let names: Vec<_> = team.iter().map(|m| m.robot.name.as_str()).collect();
    assert_eq!(names, ["spot_1", "spot_2", "spot_3", "husky_1"]);
}
