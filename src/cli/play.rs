//! `metaprl play`: a person plays a variant with the keyboard, the board redrawn after each move.
//!
//! On a terminal, keys act at once (raw mode); with piped input, each character of each line is
//! a key, so a game can be scripted: `echo "1 0 5" | metaprl play hanoi:3`.

use std::io::{BufRead, IsTerminal, Write};

use crate::env::{AnyEnv, Env, EnvSpec, Family};
use crate::experiment::interrupt;
use anyhow::Result;
use crossterm::event::{self, Event, KeyCode, KeyEventKind};
use crossterm::{cursor, execute, terminal};

enum Input {
    Act(usize),
    Restart,
    Quit,
    Ignore,
}

/// Keys: digits pick an action by index; arrows or w/a/s/d move (Stacking, Hiking; CartPole:
/// left/right); space or Enter stacks; r restarts; q or Esc quits.
fn key_input(family: Family, code: KeyCode) -> Input {
    let grid = matches!(family, Family::Stacking | Family::Hiking);
    match code {
        KeyCode::Char('q') | KeyCode::Esc => Input::Quit,
        KeyCode::Char('r') => Input::Restart,
        KeyCode::Char(c @ '0'..='9') => Input::Act(c as usize - '0' as usize),
        KeyCode::Up | KeyCode::Char('w') if grid => Input::Act(0),
        KeyCode::Down | KeyCode::Char('s') if grid => Input::Act(1),
        KeyCode::Left | KeyCode::Char('a') if grid => Input::Act(2),
        KeyCode::Right | KeyCode::Char('d') if grid => Input::Act(3),
        KeyCode::Left | KeyCode::Char('a') if family == Family::CartPole => Input::Act(0),
        KeyCode::Right | KeyCode::Char('d') if family == Family::CartPole => Input::Act(1),
        KeyCode::Char(' ') | KeyCode::Enter if family == Family::Stacking => Input::Act(4),
        _ => Input::Ignore,
    }
}

struct Game {
    spec: EnvSpec,
    env: AnyEnv,
    obs: Vec<f32>,
    seed: u64,
    total: f32,
    last: String,
}

impl Game {
    fn restart(&mut self) {
        self.env.reset(self.seed, &mut self.obs);
        self.total = 0.0;
        self.last = "new episode".into();
    }

    /// Apply one input; returns false when the game should end.
    fn apply(&mut self, input: Input) -> bool {
        match input {
            Input::Quit => return false,
            Input::Restart => self.restart(),
            Input::Ignore => {}
            Input::Act(a) if a >= self.env.n_actions() => self.last = format!("no action {a}"),
            Input::Act(a) => {
                let s = self.env.step(a, &mut self.obs);
                self.total += s.reward;
                let name = self.env.action_names()[a];
                self.last = format!("{name}: reward {:+}", s.reward);
                if s.terminated {
                    let opt = self
                        .env
                        .optimal_steps()
                        .map(|o| format!(" (optimum {o})"))
                        .unwrap_or_default();
                    self.last += &format!(
                        " - done in {} steps{opt}, return {}; r restarts",
                        self.env.elapsed_steps(),
                        self.total
                    );
                } else if s.truncated {
                    self.last += " - step limit reached; r restarts";
                }
            }
        }
        true
    }

    fn screen(&self) -> String {
        let actions: Vec<String> = self
            .env
            .action_names()
            .iter()
            .enumerate()
            .map(|(i, a)| format!("{i} {a}"))
            .collect();
        let keys = match self.spec.family {
            Family::Stacking => "arrows/wasd move, space stacks",
            Family::Hiking => "arrows/wasd move",
            Family::CartPole => "left/right push",
            Family::Hanoi => "digits move a disc",
        };
        format!(
            "{}  step {}  return {}\n\n{}\n{}\nkeys: {keys}; digits = actions ({}); r restart, q quit\n",
            self.spec,
            self.env.elapsed_steps(),
            self.total,
            self.env.render(),
            self.last,
            actions.join(", ")
        )
    }
}

pub fn play(spec: &str, seed: u64) -> Result<()> {
    let spec = EnvSpec::parse(spec)?;
    let env = spec.make();
    let obs = vec![0.0; env.obs_dim()];
    let mut game = Game {
        spec,
        env,
        obs,
        seed,
        total: 0.0,
        last: String::new(),
    };
    game.restart();
    if std::io::stdin().is_terminal() {
        play_terminal(&mut game)
    } else {
        play_lines(&mut game)
    }
}

fn play_lines(game: &mut Game) -> Result<()> {
    // A blocking read cannot poll the signal flag, and a game has nothing to save.
    interrupt::exit_at_first_signal();
    println!("{}", game.screen());
    for line in std::io::stdin().lock().lines() {
        for ch in line?.chars() {
            let input = key_input(game.spec.family, KeyCode::Char(ch));
            if matches!(input, Input::Ignore) {
                continue;
            }
            if !game.apply(input) {
                return Ok(());
            }
            println!("{}", game.screen());
        }
    }
    Ok(())
}

fn play_terminal(game: &mut Game) -> Result<()> {
    terminal::enable_raw_mode()?;
    let result = (|| -> Result<()> {
        let mut out = std::io::stdout();
        loop {
            execute!(out, terminal::Clear(terminal::ClearType::All), cursor::MoveTo(0, 0))?;
            // Raw mode needs explicit carriage returns.
            write!(out, "{}", game.screen().replace('\n', "\r\n"))?;
            out.flush()?;
            // Raw mode turns Ctrl-C into a key; SIGTERM and SIGHUP still come as signals, seen
            // within a poll's wait.
            while !event::poll(std::time::Duration::from_millis(100))? {
                interrupt::check("the game")?;
            }
            if let Event::Key(key) = event::read()?
                && key.kind == KeyEventKind::Press
                && !game.apply(key_input(game.spec.family, key.code))
            {
                return Ok(());
            }
        }
    })();
    terminal::disable_raw_mode()?;
    println!();
    result
}
