//! Tests of the `config` module: defaults, serde and validation, the update schedule.

use super::*;

#[test]
fn defaults_follow_the_paper_and_openai_maddpg() {
    let c = TrainConfig::default();
    assert_eq!((c.gamma, c.tau), (0.95, 0.01)); // paper, Table I
    assert_eq!((c.grad_clip, c.actor_reg), (0.5, 1e-3)); // openai/maddpg
    assert_eq!((c.lr_actor, c.lr_critic, c.batch_size), (3e-4, 1e-3, 32));
    assert_eq!((c.replay_capacity, c.warmup_transitions), (10_000, 500));
    assert_eq!((c.gumbel_temperature, c.updates_per_round), (1.0, 0.25));
    assert_eq!(c.weight_decay, 0.0);
    assert!(c.validate().is_ok());
}

#[test]
fn json_round_trip_is_exact_and_missing_fields_take_defaults() {
    let c = TrainConfig {
        lr_actor: 1.0 / 3.0 * 1e-3,
        seed: 42,
        ..TrainConfig::default()
    };
    let json = serde_json::to_string(&c).expect("json");
    let back: TrainConfig = serde_json::from_str(&json).expect("parse");
    assert_eq!(back, c);
    let partial: TrainConfig = serde_json::from_str(r#"{"gamma": 0.9}"#).expect("parse");
    assert_eq!(partial.gamma, 0.9);
    assert_eq!(partial.tau, 0.01);
    let err = serde_json::from_str::<TrainConfig>(r#"{"gama": 0.9}"#).expect_err("a typo");
    assert!(err.to_string().contains("unknown field `gama`"), "{err}");
}

#[test]
fn validation_refuses_values_that_cannot_train() {
    let bad = [
        (
            TrainConfig {
                gamma: 1.5,
                ..TrainConfig::default()
            },
            "gamma",
        ),
        (
            TrainConfig {
                tau: 0.0,
                ..TrainConfig::default()
            },
            "tau",
        ),
        (
            TrainConfig {
                lr_actor: f64::NAN,
                ..TrainConfig::default()
            },
            "lr_actor",
        ),
        (
            TrainConfig {
                batch_size: 0,
                ..TrainConfig::default()
            },
            "batch_size",
        ),
        (
            TrainConfig {
                adam_beta2: 1.0,
                ..TrainConfig::default()
            },
            "adam_beta2",
        ),
        (
            TrainConfig {
                ema_decay: 1.0,
                ..TrainConfig::default()
            },
            "ema_decay",
        ),
    ];
    for (c, field) in bad {
        match c.validate() {
            Err(ConfigError::OutOfRange { field: got, .. }) => assert_eq!(got, field, "{c:?}"),
            other => panic!("{field}: expected an out-of-range error, got {other:?}"),
        }
    }
}

#[test]
fn updates_start_after_the_warm_up_at_the_configured_rate() {
    let c = TrainConfig::default(); // warm-up 500, 0.25 per round, batch 32
    for (seen, due) in [(0, 0), (499, 0), (500, 0), (503, 0), (504, 1), (900, 100)] {
        assert_eq!(c.updates_due(seen), due, "seen {seen}");
    }
    let every_step = TrainConfig {
        warmup_transitions: 0,
        updates_per_round: 1.0,
        batch_size: 4,
        ..TrainConfig::default()
    };
    assert_eq!(every_step.updates_due(3), 0); // not a full batch yet
    assert_eq!(every_step.updates_due(10), 10);
}
