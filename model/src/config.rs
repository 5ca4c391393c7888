//! The one merge rule of every Pliant configuration file: a user's
//! partial TOML over the embedded defaults.

/// Deep merge of a configuration written by a user (`over`) into its
/// defaults (`base`), the one rule every Pliant configuration follows:
///
/// - a table merges key by key, at any depth (`[plant.switches]` with one key
///   changes that key alone);
/// - an array of tables (`[[plant.joint]]`) merges entry by entry, by index:
///   the file's i-th entry over the defaults' i-th; entries beyond the
///   defaults' length are taken whole, and the defaults' entries beyond the
///   file's stay as they are (so a file can change the first joints alone,
///   or, with empty `[[joint]]` headers before it, any one joint);
/// - every other value (numbers, strings, plain arrays such as `kp = [...]`,
///   matrices as lists of rows) replaces the default whole.
///
/// Keys the defaults lack are kept: whoever reads the result refuses them.
pub fn merge_toml(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match base.get_mut(&key) {
            Some(b) => merge_value(b, value),
            None => {
                base.insert(key, value);
            }
        }
    }
}

fn merge_value(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => merge_toml(b, o),
        (toml::Value::Array(b), toml::Value::Array(o))
            if b.iter().chain(o.iter()).all(toml::Value::is_table) =>
        {
            for (i, entry) in o.into_iter().enumerate() {
                match b.get_mut(i) {
                    Some(be) => merge_value(be, entry),
                    None => b.push(entry),
                }
            }
        }
        (b, o) => *b = o,
    }
}
