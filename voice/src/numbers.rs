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
}
