//! `waymark-voice`: words and sound.
//!
//! The dialog state machine, intent parsing, destination matching and the phrasing of
//! instructions into English. Depends on `waymark-maps` only.
