//! The iceoryx2 configuration tipguard runs with: `ipc/iceoryx2.toml`, compiled in.

use std::sync::OnceLock;

use iceoryx2::config::Config;

/// The shipped configuration's text (`ipc/iceoryx2.toml`).
pub const ICEORYX2_TOML: &str = include_str!("../iceoryx2.toml");

/// The iceoryx2 configuration of every tipguard node ([`ICEORYX2_TOML`], parsed once; keys it
/// leaves out take iceoryx2's defaults). Allocates on the first call: every caller is at init.
pub fn iceoryx2_config() -> &'static Config {
    static CONFIG: OnceLock<Config> = OnceLock::new();
    CONFIG.get_or_init(|| {
        // The text is compiled in and parsed by a test of this crate: it cannot fail here.
        toml::from_str(ICEORYX2_TOML).expect("ipc/iceoryx2.toml parses (tested)")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_parses_and_keeps_the_root_and_prefix_the_python_peers_use() {
        let shipped: Config = toml::from_str(ICEORYX2_TOML).unwrap();
        let defaults = Config::default();
        assert_eq!(shipped.global.prefix, defaults.global.prefix);
        assert_eq!(shipped.global.root_path(), defaults.global.root_path());
        assert!(
            std::ptr::eq(iceoryx2_config(), iceoryx2_config()),
            "parsed once"
        );
    }
}
