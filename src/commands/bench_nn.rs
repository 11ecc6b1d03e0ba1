//! naohrl bench nn (stub).

pub fn execute(_ctx: &super::Ctx) -> anyhow::Result<()> {
    Err(super::not_yet("bench nn"))
}
