//! Which key code does what, and the press filter (edge on press, autorepeat ignored, bounces
//! debounced).

use super::EpisodeAction;
use super::event::{EV_KEY, InputEvent, KEY_PRESS};
use serde::Deserialize;

/// A Linux key code (`KEY_A` = 30, …), written in config files as a number or a name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct KeyCode(pub u16);

/// Names of the codes foot pedals are commonly set to send (`<linux/input-event-codes.h>`).
const NAMES: &[(&str, u16)] = &[
    ("KEY_ESC", 1),
    ("KEY_1", 2),
    ("KEY_2", 3),
    ("KEY_3", 4),
    ("KEY_4", 5),
    ("KEY_5", 6),
    ("KEY_6", 7),
    ("KEY_7", 8),
    ("KEY_8", 9),
    ("KEY_9", 10),
    ("KEY_0", 11),
    ("KEY_TAB", 15),
    ("KEY_Q", 16),
    ("KEY_W", 17),
    ("KEY_E", 18),
    ("KEY_R", 19),
    ("KEY_T", 20),
    ("KEY_Y", 21),
    ("KEY_U", 22),
    ("KEY_I", 23),
    ("KEY_O", 24),
    ("KEY_P", 25),
    ("KEY_ENTER", 28),
    ("KEY_LEFTCTRL", 29),
    ("KEY_A", 30),
    ("KEY_S", 31),
    ("KEY_D", 32),
    ("KEY_F", 33),
    ("KEY_G", 34),
    ("KEY_H", 35),
    ("KEY_J", 36),
    ("KEY_K", 37),
    ("KEY_L", 38),
    ("KEY_LEFTSHIFT", 42),
    ("KEY_Z", 44),
    ("KEY_X", 45),
    ("KEY_C", 46),
    ("KEY_V", 47),
    ("KEY_B", 48),
    ("KEY_N", 49),
    ("KEY_M", 50),
    ("KEY_LEFTALT", 56),
    ("KEY_SPACE", 57),
    ("KEY_F1", 59),
    ("KEY_F2", 60),
    ("KEY_F3", 61),
    ("KEY_F4", 62),
    ("KEY_F5", 63),
    ("KEY_F6", 64),
    ("KEY_F7", 65),
    ("KEY_F8", 66),
    ("KEY_F9", 67),
    ("KEY_F10", 68),
    ("KEY_F11", 87),
    ("KEY_F12", 88),
    ("KEY_HOME", 102),
    ("KEY_UP", 103),
    ("KEY_PAGEUP", 104),
    ("KEY_LEFT", 105),
    ("KEY_RIGHT", 106),
    ("KEY_END", 107),
    ("KEY_DOWN", 108),
    ("KEY_PAGEDOWN", 109),
    ("KEY_VOLUMEDOWN", 114),
    ("KEY_VOLUMEUP", 115),
    ("KEY_PLAYPAUSE", 164),
    ("KEY_NEXTSONG", 163),
    ("KEY_PREVIOUSSONG", 165),
    ("KEY_F13", 183),
    ("KEY_F14", 184),
    ("KEY_F15", 185),
    ("BTN_LEFT", 0x110),
    ("BTN_RIGHT", 0x111),
    ("BTN_MIDDLE", 0x112),
    ("BTN_0", 0x100),
    ("BTN_1", 0x101),
    ("BTN_2", 0x102),
];

impl KeyCode {
    /// `KEY_A` (30): the left pedal of a 3-pedal USB foot switch in its default setting.
    pub const KEY_A: KeyCode = KeyCode(30);
    /// `KEY_B` (48): the middle pedal.
    pub const KEY_B: KeyCode = KeyCode(48);
    /// `KEY_C` (46): the right pedal.
    pub const KEY_C: KeyCode = KeyCode(46);

    /// Parses `KEY_A`, `key_a`, `a` (a letter or digit) or a number (`30`, `0x1e`).
    pub fn parse(s: &str) -> Option<Self> {
        let t = s.trim();
        if let Some(hex) = t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
            return u16::from_str_radix(hex, 16).ok().map(KeyCode);
        }
        if let Ok(n) = t.parse::<u16>() {
            return Some(KeyCode(n));
        }
        let upper = t.to_ascii_uppercase();
        let full = if upper.starts_with("KEY_") || upper.starts_with("BTN_") {
            upper
        } else {
            format!("KEY_{upper}")
        };
        NAMES
            .iter()
            .find(|(n, _)| *n == full)
            .map(|(_, c)| KeyCode(*c))
    }

    /// The code's name, if it is one of the common ones, else its number.
    pub fn name(self) -> String {
        NAMES
            .iter()
            .find(|(_, c)| *c == self.0)
            .map_or_else(|| self.0.to_string(), |(n, _)| (*n).to_string())
    }
}

impl<'de> Deserialize<'de> for KeyCode {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(u16),
            Name(String),
        }
        match Raw::deserialize(d)? {
            Raw::Num(n) => Ok(KeyCode(n)),
            Raw::Name(s) => KeyCode::parse(&s).ok_or_else(|| {
                serde::de::Error::custom(format!(
                    "unknown key `{s}`: use a name such as KEY_A, KEY_PAGEDOWN, BTN_LEFT or the \
                     number (`evtest` shows what the pedal sends)"
                ))
            }),
        }
    }
}

/// Which key codes trigger which episode action.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyMap {
    /// Start an episode, or stop and save the running one (default: `KEY_B`, the middle pedal).
    pub toggle: Vec<KeyCode>,
    /// Throw the running episode away (default: `KEY_A`, the left pedal).
    pub discard: Vec<KeyCode>,
    /// Save the running episode and start the next one (default: `KEY_C`, the right pedal).
    pub next: Vec<KeyCode>,
}

impl Default for KeyMap {
    fn default() -> Self {
        Self {
            toggle: vec![KeyCode::KEY_B],
            discard: vec![KeyCode::KEY_A],
            next: vec![KeyCode::KEY_C],
        }
    }
}

impl KeyMap {
    /// The action of a key code, if it has one (discard first, then toggle, then next, should
    /// a code be listed twice).
    pub fn action(&self, code: u16) -> Option<EpisodeAction> {
        let has = |v: &[KeyCode]| v.iter().any(|k| k.0 == code);
        if has(&self.discard) {
            Some(EpisodeAction::Discard)
        } else if has(&self.toggle) {
            Some(EpisodeAction::Toggle)
        } else if has(&self.next) {
            Some(EpisodeAction::Next)
        } else {
            None
        }
    }

    /// One line describing the mapping, for the startup message.
    pub fn describe(&self) -> String {
        let names = |v: &[KeyCode]| {
            if v.is_empty() {
                "-".to_string()
            } else {
                v.iter().map(|k| k.name()).collect::<Vec<_>>().join("/")
            }
        };
        format!(
            "{} = start/stop, {} = discard, {} = save and start the next",
            names(&self.toggle),
            names(&self.discard),
            names(&self.next)
        )
    }
}

/// Turns key events into actions: only presses count (releases and autorepeats do not), and a
/// press of the same key within the debounce time of the last accepted one is a bounce. Times
/// are the events' own timestamps, so a reader that falls behind does not merge real presses.
#[derive(Debug, Clone)]
pub struct PressFilter {
    map: KeyMap,
    debounce_us: i64,
    last: Vec<(u16, i64)>,
    bounces: u64,
}

impl PressFilter {
    /// A filter for `map` with `debounce_ms`.
    pub fn new(map: KeyMap, debounce_ms: u64) -> Self {
        Self {
            map,
            debounce_us: i64::try_from(debounce_ms.saturating_mul(1000)).unwrap_or(i64::MAX),
            last: Vec::new(),
            bounces: 0,
        }
    }

    /// The action `ev` triggers, if any.
    pub fn on_event(&mut self, ev: &InputEvent) -> Option<EpisodeAction> {
        if ev.kind != EV_KEY || ev.value != KEY_PRESS {
            return None;
        }
        let action = self.map.action(ev.code)?;
        let t = ev.micros();
        match self.last.iter_mut().find(|(c, _)| *c == ev.code) {
            Some((_, last)) => {
                let dt = t - *last;
                // A clock stepped backwards (dt < 0) is not a bounce.
                if (0..self.debounce_us).contains(&dt) {
                    self.bounces += 1;
                    return None;
                }
                *last = t;
            }
            None => self.last.push((ev.code, t)),
        }
        Some(action)
    }

    /// Presses ignored as bounces.
    pub fn bounces(&self) -> u64 {
        self.bounces
    }
}

#[cfg(test)]
mod tests {
    use super::super::event::{KEY_RELEASE, KEY_REPEAT};
    use super::*;

    #[test]
    fn key_names_and_numbers_parse() {
        assert_eq!(KeyCode::parse("KEY_A"), Some(KeyCode(30)));
        assert_eq!(KeyCode::parse("key_b"), Some(KeyCode(48)));
        assert_eq!(KeyCode::parse("c"), Some(KeyCode(46)));
        assert_eq!(KeyCode::parse("pagedown"), Some(KeyCode(109)));
        assert_eq!(KeyCode::parse("BTN_LEFT"), Some(KeyCode(0x110)));
        assert_eq!(KeyCode::parse("30"), Some(KeyCode(30)));
        assert_eq!(KeyCode::parse("0x1e"), Some(KeyCode(30)));
        assert_eq!(KeyCode::parse("KEY_NOPE"), None);
        assert_eq!(KeyCode(48).name(), "KEY_B");
        assert_eq!(KeyCode(999).name(), "999");
        // No two names share a code.
        for (i, (a, ca)) in NAMES.iter().enumerate() {
            for (b, cb) in &NAMES[i + 1..] {
                assert!(a != b && ca != cb, "{a} / {b}");
            }
        }
    }

    #[test]
    fn default_mapping_of_a_three_pedal_switch() {
        let m = KeyMap::default();
        assert_eq!(m.action(30), Some(EpisodeAction::Discard));
        assert_eq!(m.action(48), Some(EpisodeAction::Toggle));
        assert_eq!(m.action(46), Some(EpisodeAction::Next));
        assert_eq!(m.action(31), None);
        assert_eq!(
            m.describe(),
            "KEY_B = start/stop, KEY_A = discard, KEY_C = save and start the next"
        );
    }

    #[test]
    fn presses_are_edge_triggered_debounced_and_repeats_ignored() {
        let mut f = PressFilter::new(KeyMap::default(), 200);
        let ms = |m: i64| m * 1000;
        let mut got = Vec::new();
        let events = [
            InputEvent::key(ms(1000), 48, KEY_PRESS),   // toggle
            InputEvent::key(ms(1010), 48, KEY_RELEASE), // release: nothing
            InputEvent::key(ms(1030), 48, KEY_PRESS),   // bounce 30 ms later
            InputEvent::key(ms(1300), 48, KEY_REPEAT),  // held: autorepeat
            InputEvent::key(ms(1350), 48, KEY_REPEAT),
            InputEvent::key(ms(1400), 48, KEY_RELEASE),
            InputEvent::key(ms(1100), 30, KEY_PRESS), // another key is not debounced by 48
            InputEvent::key(ms(1600), 48, KEY_PRESS), // a real second press
            InputEvent::syn(ms(1600)),
            InputEvent::key(ms(1700), 31, KEY_PRESS), // unmapped
            InputEvent::key(ms(500), 48, KEY_PRESS),  // clock stepped back: accepted
        ];
        for e in &events {
            if let Some(a) = f.on_event(e) {
                got.push(a);
            }
        }
        use EpisodeAction::{Discard, Toggle};
        assert_eq!(got, vec![Toggle, Discard, Toggle, Toggle]);
        assert_eq!(f.bounces(), 1);
    }
}
