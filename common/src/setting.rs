//! Settings replaced by name: `--set search.simulations=400` for ours, `--set dqn.discount=0.9`
//! for a peer. A configuration is read through its serde form, so that the names a user
//! types are the ones its saved JSON shows, and no field needs code of its own.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// `config` with the field at the dotted `path` replaced by `value`, read as JSON, or as a
/// string if it is not JSON; `names` says where the names come from, for the error of an
/// unknown one. Whether the new value makes sense is the configuration's own `validate`.
pub fn replaced<T: Serialize + DeserializeOwned>(
    config: &T,
    path: &str,
    value: &str,
    names: &str,
) -> Result<T, String> {
    let mut tree = serde_json::to_value(config).map_err(|e| e.to_string())?;
    let mut slot = &mut tree;
    for part in path.split('.') {
        slot = slot
            .as_object_mut()
            .and_then(|o| o.get_mut(part))
            .ok_or_else(|| format!("`{path}`: no such setting (the names are {names})"))?;
    }
    *slot = serde_json::from_str(value).unwrap_or_else(|_| serde_json::Value::String(value.to_string()));
    serde_json::from_value(tree).map_err(|e| format!("`{path} = {value}`: {e}"))
}
