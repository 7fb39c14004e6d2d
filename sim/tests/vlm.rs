//! The simulated VLM answers from the world only: on every object of the built-in worlds and
//! a mix of questions (the planner's, ones built from the object's own facts, and ones about
//! things the world does not hold), every word of an answer is a word the world holds about
//! the object, so no word of a question reaches the answer unless it is the world's fact; a
//! question about an attribute gets that attribute's value.

use sim::vlm::{describe, fact_words, value_text, words};
use sim::{World, WorldSpec};

const QUESTIONS: [&str; 9] = [
    "describe its condition and anything unusual",
    "Report what is going on.",
    "Is there a traffic blockade or an explosion here?",
    "signs of chemical leakage, spills or people in distress",
    "signs of an intruder",
    "visible damage",
    "Is the unicorn levitating above the volcano?",
    "observed regarding nothing specific",
    "",
];

fn worlds() -> Vec<WorldSpec> {
    ["sim_site", "triage_park", "yard"]
        .iter()
        .map(|w| WorldSpec::builtin(w).unwrap())
        .collect()
}

#[test]
fn every_answer_word_is_a_fact_of_the_object() {
    let mut checked = 0;
    for world in worlds() {
        for o in &world.objects {
            let facts = fact_words(o);
            let own: Vec<String> = o
                .attributes
                .keys()
                .map(|k| format!("what about its {k}?"))
                .collect();
            for q in QUESTIONS
                .iter()
                .copied()
                .chain(own.iter().map(String::as_str))
            {
                let a = describe(o, q);
                for w in words(&a.text) {
                    assert!(
                        facts.contains(&w),
                        "{}/{}: {w:?} of the answer {:?} to {q:?} is not in the world's facts",
                        world.name,
                        o.name,
                        a.text
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 100, "{checked}");
}

#[test]
fn a_question_about_an_attribute_gets_its_value() {
    for world in worlds() {
        for o in &world.objects {
            for (k, v) in &o.attributes {
                let q = format!("Tell me about the {}.", k.replace('_', " "));
                let a = describe(o, &q);
                assert!(
                    a.text.contains(&format!("{k}: {}", value_text(v))),
                    "{}/{}: {q:?} → {:?}",
                    world.name,
                    o.name,
                    a.text
                );
                assert!(a.relevant.contains_key(k));
            }
        }
    }
}

#[test]
fn the_answer_carries_the_fact_asked_about_and_only_the_relevant_ones() {
    let world = WorldSpec::builtin("triage_park").unwrap();
    let barrel = world.object("chemical_barrel_1").unwrap();
    let a = describe(barrel, "Is the barrel leaking?");
    assert!(a.text.contains("condition: leaking"), "{}", a.text);
    assert!(!a.text.contains("hazmat_label"), "{}", a.text);
    let a = describe(barrel, "any damaged parts?");
    assert!(a.text.contains("damage: dented side"), "{}", a.text);
    assert!(!a.text.contains("condition"), "{}", a.text);
    // A question the world has nothing on gets the object's facts, not the question back.
    let a = describe(barrel, "Is there a blockade?");
    assert!(!a.text.to_lowercase().contains("blockade"), "{}", a.text);
    assert!(a.text.contains("condition: leaking"), "{}", a.text);
    assert!(a.relevant.is_empty());
}

#[test]
fn the_world_answers_what_describe_says_and_refusals_ignore_the_question() {
    let spec = WorldSpec::builtin("triage_park").unwrap();
    let barrel = spec.object("chemical_barrel_1").unwrap().clone();
    let mut world = World::new(spec, 1);
    let near = world
        .add_robot(
            "spot_1",
            sim::Profile::of(behaviors::team::Platform::Spot),
            [barrel.position[0] - 3.0, barrel.position[1], 0.0],
        )
        .unwrap();
    let far = world
        .add_robot(
            "jackal_1",
            sim::Profile::of(behaviors::team::Platform::Jackal),
            [0.0, 0.0, 1.57],
        )
        .unwrap();
    let q = "is it leaking after the explosion?";
    let seen = world.vlm(near, "chemical_barrel_1", q).unwrap();
    assert!(seen.visible, "{}", seen.answer);
    assert_eq!(seen.answer, describe(&barrel, q).text);
    let a = world.vlm(far, "chemical_barrel_1", q).unwrap();
    let b = world.vlm(far, "chemical_barrel_1", "explosion").unwrap();
    assert!(!a.visible);
    assert_eq!(a.answer, b.answer);
    assert!(!a.answer.contains("explosion"), "{}", a.answer);
}
