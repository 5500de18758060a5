//! Text normalisation and spoken numbers.
//!
//! Speech recognisers write numbers as words, and people say room numbers in many ways:
//! "one oh four", "one zero four", "one hundred and four", "a hundred and four",
//! "one hundred four" and "104" all mean room 104; "one ten" is 110 and "ten" is 10.
//! [`normalize`] lowercases a text, turns punctuation into spaces and rewrites every
//! spoken number as digits, so that the rest of the crate compares digits with digits.

/// Lowercases `text`, replaces punctuation by spaces (apostrophes inside words are kept,
/// so "men's" stays one word) and rewrites spoken numbers as digits.
///
/// ```
/// use waymark_voice::numbers::normalize;
/// assert_eq!(normalize("Room one oh four!"), "room 104");
/// assert_eq!(normalize("a hundred and four"), "104");
/// assert_eq!(normalize("Room 1-0-4"), "room 104");
/// ```
pub fn normalize(text: &str) -> String {
    let words = split_words(text);
    let refs: Vec<&str> = words.iter().map(String::as_str).collect();
    words_to_digits(&refs).join(" ")
}

/// Lowercases and splits into words at anything that is not a letter, a digit or an
/// apostrophe between letters.
pub fn split_words(text: &str) -> Vec<String> {
    let lower = text.to_lowercase();
    let chars: Vec<char> = lower.chars().collect();
    let mut words = Vec::new();
    let mut current = String::new();
    for (i, &c) in chars.iter().enumerate() {
        let keep = c.is_alphanumeric()
            || ((c == '\'' || c == '’')
                && i > 0
                && chars[i - 1].is_alphabetic()
                && chars.get(i + 1).is_some_and(|n| n.is_alphabetic()));
        if keep {
            current.push(if c == '’' { '\'' } else { c });
        } else if !current.is_empty() {
            words.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        words.push(current);
    }
    words
}

/// Rewrites runs of number words in already split, lowercase words as digit strings.
///
/// A run is a sequence of *groups* that are written one after the other, the way room
/// numbers are read out: "one" "oh" "four" → `104`, "one" "ten" → `110`, "one"
/// "twenty five" → `125`. A group is a single digit word, a teen, a tens word with an
/// optional unit ("twenty five"), a cardinal with "hundred"/"thousand" ("one hundred
/// and four") or a word of digits ("104"). "oh"/"o" count as zero only after another
/// group; "a" counts as one only before "hundred"/"thousand"; "double"/"triple" repeat
/// the next digit.
pub fn words_to_digits(words: &[&str]) -> Vec<String> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < words.len() {
        let mut run = String::new();
        let mut j = i;
        while let Some((digits, next)) = group(words, j, !run.is_empty()) {
            run.push_str(&digits);
            j = next;
        }
        if run.is_empty() {
            out.push(words[i].to_string());
            i += 1;
        } else {
            out.push(run);
            i = j;
        }
    }
    out
}

/// The value of a single digit word (0–9).
fn unit(word: &str) -> Option<u64> {
    Some(match word {
        "zero" | "nought" => 0,
        "one" => 1,
        "two" => 2,
        "three" => 3,
        "four" => 4,
        "five" => 5,
        "six" => 6,
        "seven" => 7,
        "eight" => 8,
        "nine" => 9,
        _ => return None,
    })
}

/// The value of a teen word (10–19).
fn teen(word: &str) -> Option<u64> {
    Some(match word {
        "ten" => 10,
        "eleven" => 11,
        "twelve" => 12,
        "thirteen" => 13,
        "fourteen" => 14,
        "fifteen" => 15,
        "sixteen" => 16,
        "seventeen" => 17,
        "eighteen" => 18,
        "nineteen" => 19,
        _ => return None,
    })
}

/// The value of a tens word (20–90).
fn tens(word: &str) -> Option<u64> {
    Some(match word {
        "twenty" => 20,
        "thirty" => 30,
        "forty" | "fourty" => 40,
        "fifty" => 50,
        "sixty" => 60,
        "seventy" => 70,
        "eighty" => 80,
        "ninety" => 90,
        _ => return None,
    })
}

fn is_digits(word: &str) -> bool {
    !word.is_empty() && word.chars().all(|c| c.is_ascii_digit())
}

/// A number below 100 in words starting at `i`: a unit, a teen, or tens with an
/// optional unit. Returns the value and the index after it.
fn below_hundred(words: &[&str], i: usize) -> Option<(u64, usize)> {
    let w = *words.get(i)?;
    if let Some(t) = tens(w) {
        if let Some(u) = words.get(i + 1).and_then(|n| unit(n)).filter(|&u| u > 0) {
            return Some((t + u, i + 2));
        }
        return Some((t, i + 1));
    }
    if let Some(t) = teen(w) {
        return Some((t, i + 1));
    }
    unit(w).map(|u| (u, i + 1))
}

/// A parser of a number at an index: its value and the index after it.
type Parser = fn(&[&str], usize) -> Option<(u64, usize)>;

/// After a multiplier word ("hundred", "thousand") at `i - 1`: an optional "and" and
/// a remainder below `limit`, parsed by `rest`. Returns the remainder (0 if none) and
/// the index after it. "and" is consumed only when a remainder follows it.
fn remainder(words: &[&str], i: usize, rest: Parser) -> (u64, usize) {
    let start = if words.get(i) == Some(&"and") {
        i + 1
    } else {
        i
    };
    match rest(words, start) {
        Some((v, next)) => (v, next),
        None => (0, i),
    }
}

/// A number below 1000: `[unit|"a"] hundred [and] [below_hundred]` or `below_hundred`.
fn below_thousand(words: &[&str], i: usize) -> Option<(u64, usize)> {
    let w = *words.get(i)?;
    if w == "hundred" {
        let (r, next) = remainder(words, i + 1, below_hundred);
        return Some((100 + r, next));
    }
    let head = if w == "a" {
        if words.get(i + 1) == Some(&"hundred") {
            Some((1, i + 1))
        } else {
            None
        }
    } else {
        below_hundred(words, i)
    };
    let (h, next) = head?;
    if words.get(next) == Some(&"hundred") && (1..=99).contains(&h) {
        let (r, after) = remainder(words, next + 1, below_hundred);
        return Some((h * 100 + r, after));
    }
    Some((h, next))
}

/// A cardinal below a million: `[below_thousand] thousand [and] [below_thousand]` or
/// `below_thousand`.
fn cardinal(words: &[&str], i: usize) -> Option<(u64, usize)> {
    let w = *words.get(i)?;
    if w == "thousand" {
        let (r, next) = remainder(words, i + 1, below_thousand);
        return Some((1000 + r, next));
    }
    let (h, next) = if w == "a" && words.get(i + 1) == Some(&"thousand") {
        (1, i + 1)
    } else {
        below_thousand(words, i)?
    };
    if words.get(next) == Some(&"thousand") && h > 0 {
        let (r, after) = remainder(words, next + 1, below_thousand);
        return Some((h * 1000 + r, after));
    }
    Some((h, next))
}

/// One group of a number run starting at `i`, as digits, and the index after it.
/// `continuing`: a group was already read, so "oh"/"o" mean zero.
fn group(words: &[&str], i: usize, continuing: bool) -> Option<(String, usize)> {
    let w = *words.get(i)?;
    if is_digits(w) {
        return Some((w.to_string(), i + 1));
    }
    let zero_word = |x: &str| x == "oh" || x == "o";
    if continuing && zero_word(w) {
        return Some(("0".to_string(), i + 1));
    }
    if w == "double" || w == "triple" {
        let n = if w == "double" { 2 } else { 3 };
        let next = *words.get(i + 1)?;
        let digit = match unit(next) {
            Some(d) => d,
            None if zero_word(next) => 0,
            None => return None,
        };
        return Some((digit.to_string().repeat(n), i + 2));
    }
    cardinal(words, i).map(|(v, next)| (v.to_string(), next))
}

/// The words of a digit (0–9); "oh" for zero when `oh` is true.
fn digit_word(d: u8, oh: bool) -> &'static str {
    match d {
        0 if oh => "oh",
        0 => "zero",
        1 => "one",
        2 => "two",
        3 => "three",
        4 => "four",
        5 => "five",
        6 => "six",
        7 => "seven",
        8 => "eight",
        _ => "nine",
    }
}

const TEENS: [&str; 10] = [
    "ten",
    "eleven",
    "twelve",
    "thirteen",
    "fourteen",
    "fifteen",
    "sixteen",
    "seventeen",
    "eighteen",
    "nineteen",
];
const TENS: [&str; 10] = [
    "", "", "twenty", "thirty", "forty", "fifty", "sixty", "seventy", "eighty", "ninety",
];

fn push_below_hundred(n: u64, out: &mut Vec<&'static str>) {
    match n {
        0..=9 => out.push(digit_word(n as u8, false)),
        10..=19 => out.push(TEENS[(n - 10) as usize]),
        _ => {
            out.push(TENS[(n / 10) as usize]);
            if !n.is_multiple_of(10) {
                out.push(digit_word((n % 10) as u8, false));
            }
        }
    }
}

fn push_below_thousand(n: u64, and: bool, out: &mut Vec<&'static str>) {
    if n >= 100 {
        out.push(digit_word((n / 100) as u8, false));
        out.push("hundred");
        if !n.is_multiple_of(100) {
            if and {
                out.push("and");
            }
            push_below_hundred(n % 100, out);
        }
    } else {
        push_below_hundred(n, out);
    }
}

/// A number as a cardinal in words, without "and" when `and` is false: 25 → "twenty
/// five", 104 → "one hundred four" (or "one hundred and four"), 1205 → "one thousand
/// two hundred five". Numbers of a million or more are read digit by digit.
///
/// ```
/// use waymark_voice::numbers::cardinal_words;
/// assert_eq!(cardinal_words(104, true), "one hundred and four");
/// assert_eq!(cardinal_words(0, false), "zero");
/// ```
pub fn cardinal_words(n: u64, and: bool) -> String {
    if n >= 1_000_000 {
        return digits_words(&n.to_string(), false);
    }
    let mut out = Vec::new();
    if n >= 1000 {
        push_below_thousand(n / 1000, and, &mut out);
        out.push("thousand");
        if !n.is_multiple_of(1000) {
            if and && n % 1000 < 100 {
                out.push("and");
            }
            push_below_thousand(n % 1000, and, &mut out);
        }
    } else {
        push_below_thousand(n, and, &mut out);
    }
    out.join(" ")
}

/// A string of digits read digit by digit, zeros as "oh" (after the first digit) when
/// `oh` is true: "104" → "one oh four". Non-digits are skipped.
pub fn digits_words(digits: &str, oh: bool) -> String {
    digits
        .bytes()
        .filter(u8::is_ascii_digit)
        .enumerate()
        .map(|(i, b)| digit_word(b - b'0', oh && i > 0))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Two digits the way they are read in a room number: "04" → "oh four", "10" → "ten",
/// "25" → "twenty five".
fn pair_words(pair: &str) -> String {
    let v: u64 = pair.parse().unwrap_or(0);
    if pair.starts_with('0') {
        format!("oh {}", digit_word((v % 10) as u8, false))
    } else {
        let mut out = Vec::new();
        push_below_hundred(v, &mut out);
        out.join(" ")
    }
}

/// A number read the way people say room numbers: 104 → "one oh four", 110 → "one
/// ten", 125 → "one twenty five", 100 → "one hundred", 1205 → "twelve oh five", 12 →
/// "twelve". Other lengths are read digit by digit.
///
/// ```
/// use waymark_voice::numbers::room_number_words;
/// assert_eq!(room_number_words("104"), "one oh four");
/// assert_eq!(room_number_words("110"), "one ten");
/// ```
pub fn room_number_words(digits: &str) -> String {
    let all_digits = is_digits(digits);
    match digits.len() {
        _ if !all_digits || digits.starts_with('0') => digits_words(digits, true),
        1 | 2 => cardinal_words(digits.parse().unwrap_or(0), false),
        3 if digits.ends_with("00") => cardinal_words(digits.parse().unwrap_or(0), false),
        3 => format!(
            "{} {}",
            digits_words(&digits[..1], false),
            pair_words(&digits[1..])
        ),
        4 if digits.ends_with("00") => format!("{} hundred", pair_words(&digits[..2])),
        4 => format!("{} {}", pair_words(&digits[..2]), pair_words(&digits[2..])),
        _ => digits_words(digits, true),
    }
}

/// Every common way of saying a room number, each of which [`normalize`] turns back
/// into `digits`: "104" → "one oh four", "one zero four", "one hundred four", "one
/// hundred and four". Sorted, without duplicates; empty when `digits` is not a number.
///
/// ```
/// use waymark_voice::numbers::room_number_spellings;
/// assert_eq!(
///     room_number_spellings("104"),
///     ["one hundred and four", "one hundred four", "one oh four", "one zero four"]
/// );
/// ```
pub fn room_number_spellings(digits: &str) -> Vec<String> {
    if !is_digits(digits) {
        return Vec::new();
    }
    let mut out = vec![
        room_number_words(digits),
        digits_words(digits, true),
        digits_words(digits, false),
    ];
    if (!digits.starts_with('0') || digits.len() == 1)
        && let Ok(n) = digits.parse::<u64>()
    {
        out.push(cardinal_words(n, false));
        out.push(cardinal_words(n, true));
    }
    out.sort();
    out.dedup();
    out.retain(|s| normalize(s) == digits);
    out
}

/// A number as an ordinal in words: 1 → "first", 3 → "third", 21 → "twenty first",
/// 40 → "fortieth".
pub fn ordinal_words(n: u64) -> String {
    let cardinal = cardinal_words(n, false);
    let (head, last) = match cardinal.rsplit_once(' ') {
        Some((h, l)) => (format!("{h} "), l.to_owned()),
        None => (String::new(), cardinal.clone()),
    };
    let last = match last.as_str() {
        "one" => "first".to_owned(),
        "two" => "second".to_owned(),
        "three" => "third".to_owned(),
        "five" => "fifth".to_owned(),
        "eight" => "eighth".to_owned(),
        "nine" => "ninth".to_owned(),
        "twelve" => "twelfth".to_owned(),
        l if l.ends_with('y') => format!("{}ieth", &l[..l.len() - 1]),
        l => format!("{l}th"),
    };
    format!("{head}{last}")
}

/// Words before a number that make it a room-like label, read as "one oh four".
const LABEL_WORDS: &[&str] = &[
    "room", "rooms", "suite", "office", "lab", "gate", "door", "unit", "number", "no",
];

/// Rewrites display text the way people say it, for a synthesizer or a recognizer
/// grammar: lowercase, punctuation dropped, numbers in words. A number after a label
/// word ("Room 104") is read like a room number ("room one oh four"); other integers
/// are cardinals ("25 metres" → "twenty five metres"); decimals are read with "point"
/// ("2.5" → "two point five").
///
/// ```
/// use waymark_voice::numbers::speakable;
/// assert_eq!(speakable("Room 104, please."), "room one oh four please");
/// assert_eq!(speakable("Turn left in 2.5 metres"), "turn left in two point five metres");
/// assert_eq!(speakable("25 metres"), "twenty five metres");
/// ```
pub fn speakable(text: &str) -> String {
    let lower = text.to_lowercase();
    let chars: Vec<char> = lower.chars().collect();
    let mut tokens: Vec<String> = Vec::new();
    let mut current = String::new();
    let flush = |current: &mut String, tokens: &mut Vec<String>| {
        if !current.is_empty() {
            tokens.push(std::mem::take(current));
        }
    };
    for (i, &c) in chars.iter().enumerate() {
        let prev = i.checked_sub(1).map(|p| chars[p]);
        let next = chars.get(i + 1).copied();
        let in_number = |x: Option<char>| x.is_some_and(|x| x.is_ascii_digit());
        if c.is_ascii_digit() {
            // Digits glued to letters ("3rd", "b12") start a new token.
            if !current.is_empty() && !current.chars().all(|x| x.is_ascii_digit() || x == '.') {
                flush(&mut current, &mut tokens);
            }
            current.push(c);
        } else if (c == '.' || c == ',') && in_number(prev) && in_number(next) {
            // "2.5" is a decimal; "1,200" a thousands separator.
            if c == '.' {
                current.push('.');
            }
        } else if c.is_alphabetic()
            || ((c == '\'' || c == '’')
                && prev.is_some_and(char::is_alphabetic)
                && next.is_some_and(char::is_alphabetic))
        {
            if current.chars().next().is_some_and(|x| x.is_ascii_digit()) {
                flush(&mut current, &mut tokens);
            }
            current.push(if c == '’' { '\'' } else { c });
        } else {
            flush(&mut current, &mut tokens);
        }
    }
    flush(&mut current, &mut tokens);
    let mut out: Vec<String> = Vec::new();
    let is_number = |t: &str| t.starts_with(|c: char| c.is_ascii_digit());
    for (i, token) in tokens.iter().enumerate() {
        if !is_number(token) {
            let suffix = matches!(token.as_str(), "st" | "nd" | "rd" | "th");
            if !(suffix && i > 0 && is_digits(&tokens[i - 1])) {
                out.push(token.clone());
            }
            continue;
        }
        let ordinal = tokens
            .get(i + 1)
            .is_some_and(|t| matches!(t.as_str(), "st" | "nd" | "rd" | "th"));
        if ordinal && let Ok(n) = token.parse::<u64>() {
            out.push(ordinal_words(n));
            continue;
        }
        let label = i > 0 && LABEL_WORDS.contains(&tokens[i - 1].as_str());
        if let Some((whole, frac)) = token.split_once('.') {
            let whole = whole
                .parse::<u64>()
                .map_or_else(|_| digits_words(whole, false), |n| cardinal_words(n, false));
            out.push(format!("{whole} point {}", digits_words(frac, false)));
        } else if label || token.len() > 6 || (token.len() > 1 && token.starts_with('0')) {
            out.push(room_number_words(token));
        } else {
            out.push(cardinal_words(token.parse().unwrap_or(0), false));
        }
    }
    out.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn room_numbers_in_all_spoken_forms() {
        for said in [
            "room one oh four",
            "room one zero four",
            "room one hundred and four",
            "room one hundred four",
            "room a hundred and four",
            "room 104",
            "Room 104.",
            "room 1 0 4",
            "room 1-0-4",
        ] {
            assert_eq!(normalize(said), "room 104", "{said}");
        }
    }

    #[test]
    fn teens_tens_and_concatenation() {
        assert_eq!(normalize("ten"), "10");
        assert_eq!(normalize("room one ten"), "room 110");
        assert_eq!(normalize("room one twenty five"), "room 125");
        assert_eq!(normalize("twenty five"), "25");
        assert_eq!(normalize("room two oh one"), "room 201");
        assert_eq!(normalize("one double oh"), "100");
        assert_eq!(normalize("one thousand two hundred and five"), "1205");
        assert_eq!(normalize("a hundred"), "100");
        assert_eq!(normalize("room nineteen"), "room 19");
    }

    #[test]
    fn words_that_are_not_numbers_stay() {
        assert_eq!(normalize("oh take me to a room"), "oh take me to a room");
        assert_eq!(
            normalize("Where is the nearest restroom?"),
            "where is the nearest restroom"
        );
        assert_eq!(normalize("men's room"), "men's room");
        // "and" is consumed only when a number follows it.
        assert_eq!(normalize("one hundred and a half"), "100 and a half");
        assert_eq!(normalize(""), "");
    }

    #[test]
    fn numbers_in_words_round_trip() {
        for n in [
            0u64, 7, 10, 19, 20, 25, 99, 100, 104, 110, 999, 1000, 1005, 1205, 99_999,
        ] {
            for and in [false, true] {
                let w = cardinal_words(n, and);
                assert_eq!(normalize(&w), n.to_string(), "{w}");
            }
        }
        assert_eq!(cardinal_words(1205, false), "one thousand two hundred five");
        assert_eq!(cardinal_words(1005, true), "one thousand and five");
        for room in [
            "101", "104", "110", "125", "100", "200", "1205", "1200", "12", "7",
        ] {
            let spellings = room_number_spellings(room);
            assert!(spellings.contains(&room_number_words(room)), "{room}");
            for s in spellings {
                assert_eq!(normalize(&s), room, "{s}");
            }
        }
        assert_eq!(room_number_spellings("110").len(), 5);
        assert!(room_number_spellings("1a").is_empty());
        assert_eq!(room_number_words("1205"), "twelve oh five");
        assert_eq!(room_number_words("100"), "one hundred");
    }

    #[test]
    fn speakable_text() {
        assert_eq!(speakable("Room 104"), "room one oh four");
        assert_eq!(speakable("Room 110."), "room one ten");
        assert_eq!(speakable("25 metres"), "twenty five metres");
        assert_eq!(
            speakable("Walk 2.5 m, then turn left!"),
            "walk two point five m then turn left"
        );
        assert_eq!(
            speakable("Did you mean Room 101? Say yes or no."),
            "did you mean room one oh one say yes or no"
        );
        assert_eq!(speakable("1,200 steps"), "one thousand two hundred steps");
        assert_eq!(speakable("the men’s room"), "the men's room");
        assert_eq!(speakable("3rd floor"), "third floor");
        assert_eq!(speakable("the 21st"), "the twenty first");
        assert_eq!(ordinal_words(40), "fortieth");
        assert_eq!(ordinal_words(12), "twelfth");
        assert_eq!(speakable(""), "");
        assert_eq!(normalize(&speakable("Room 104")), "room 104");
    }
}
