//! CartPole against Gymnasium (SPEC §1.4): replays the episodes recorded from Gymnasium 1.4.0's
//! CartPole-v1 (`scripts/record_cartpole_fixture.py`) and checks the state, the float32
//! observation, the reward and the termination / truncation flags at every step.

use metaprl::env::{CartPole, Env};
use serde::Deserialize;

const FIXTURE: &str = include_str!("fixtures/cartpole_gymnasium.json");
const TOL: f64 = 1e-6;

#[derive(Deserialize)]
struct Fixture {
    gymnasium_version: String,
    env_id: String,
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Episode {
    seed: u64,
    initial_state: [f64; 4],
    actions: Vec<usize>,
    states: Vec<[f64; 4]>,
    observations: Vec<[f64; 4]>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

fn fixture() -> Fixture {
    serde_json::from_str(FIXTURE).expect("the fixture parses")
}

#[test]
fn fixture_covers_every_way_an_episode_ends() {
    let f = fixture();
    assert_eq!(
        (f.gymnasium_version.as_str(), f.env_id.as_str()),
        ("1.4.0", "CartPole-v1")
    );
    assert_eq!(f.episodes.len(), 6);
    let lengths: Vec<usize> = f.episodes.iter().map(|e| e.actions.len()).collect();
    assert_eq!(lengths, [18, 29, 14, 500, 235, 99]);
    for e in &f.episodes {
        let t = e.actions.len();
        for (name, len) in [
            ("states", e.states.len()),
            ("observations", e.observations.len()),
            ("rewards", e.rewards.len()),
        ] {
            assert_eq!(len, t, "seed {}: {name}", e.seed);
        }
        assert_eq!((e.terminated.len(), e.truncated.len()), (t, t));
        // Only the last step ends the episode.
        assert!(
            e.terminated[..t - 1].iter().chain(&e.truncated[..t - 1]).all(|&d| !d),
            "seed {}",
            e.seed
        );
    }
    let ends: Vec<(bool, bool)> = f
        .episodes
        .iter()
        .map(|e| (e.terminated[e.actions.len() - 1], e.truncated[e.actions.len() - 1]))
        .collect();
    assert_eq!(
        ends,
        [
            (true, false),
            (true, false),
            (true, false),
            (false, true),
            (true, false),
            (true, false)
        ]
    );
    // Episode 4 leaves the track (|x| > 2.4), episode 5 drops the pole.
    assert!(f.episodes[4].states.last().unwrap()[0].abs() > 2.4);
    assert!(f.episodes[5].states.last().unwrap()[2].abs() > 0.2094);
}

#[test]
fn replays_gymnasium_trajectories() {
    let mut worst_state = 0.0f64;
    let mut worst_obs = 0.0f64;
    for e in fixture().episodes {
        let mut env = CartPole::new();
        let mut obs = [0.0f32; 4];
        env.set_state(e.initial_state, &mut obs);
        assert_eq!(env.state(), e.initial_state);
        assert_eq!(env.elapsed_steps(), 0);
        for (t, &a) in e.actions.iter().enumerate() {
            let s = env.step(a, &mut obs);
            let at = format!("seed {} step {} (action {a})", e.seed, t + 1);
            let state = env.state();
            for i in 0..4 {
                let ds = (state[i] - e.states[t][i]).abs();
                assert!(
                    ds <= TOL,
                    "{at}: state[{i}] {} vs Gymnasium {}",
                    state[i],
                    e.states[t][i]
                );
                let d_o = (f64::from(obs[i]) - e.observations[t][i]).abs();
                assert!(
                    d_o <= TOL,
                    "{at}: obs[{i}] {} vs Gymnasium {}",
                    obs[i],
                    e.observations[t][i]
                );
                worst_state = worst_state.max(ds);
                worst_obs = worst_obs.max(d_o);
            }
            assert_eq!(f64::from(s.reward), e.rewards[t], "{at}: reward");
            assert_eq!(s.terminated, e.terminated[t], "{at}: terminated");
            assert_eq!(s.truncated, e.truncated[t], "{at}: truncated");
            assert_eq!(env.elapsed_steps() as usize, t + 1, "{at}: elapsed_steps");
            // The observation is the float32 cast of the state, written in full.
            assert_eq!(obs.to_vec(), env.observation(), "{at}: incremental vs full observation");
        }
    }
    println!("largest deviation from Gymnasium: state {worst_state:e}, observation {worst_obs:e}");
}
