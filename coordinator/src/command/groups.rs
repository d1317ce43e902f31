//! `crawler groups FILE [--json]`: the [dimensional] table of a file as the eight
//! dimensionless groups, with the scales t*, V*, l*.

use std::path::PathBuf;

use super::{config, CommandError};
use crate::format::{fixed_or_none, sci_or_none};
use crate::output::ClosedForm;
use crate::topology;

/// Arguments of `crawler groups`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A file with a [dimensional] table (a topology works).
    file: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// Print the groups.
pub fn run(args: Args) -> Result<(), CommandError> {
    let spec = topology::load_dimensional(&args.file).map_err(config)?;
    let g = &spec.groups;
    let sc = &spec.scales;
    if args.json {
        let v = serde_json::json!({
            "groups": g,
            "scales": sc,
            "closed_form": ClosedForm::of(g),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("plain data serialises")
        );
        return Ok(());
    }
    println!("{}:", args.file.display());
    println!(
        "  scales   l* = {:.6e} m   t* = {:.6e} s   V* = {:.6e} V",
        sc.l_star, sc.t_star, sc.v_star
    );
    for group in segment::model::Group::ALL {
        println!("  {:<8} = {:.6e}", group.name(), group.get(g));
    }
    let cf = ClosedForm::of(g);
    println!(
        "  closed forms: V_switch- = {:.6}  V_switch+ = {:.6}  s_switch = {}",
        cf.v_fold,
        cf.v_switch_plus,
        fixed_or_none(cf.s_switch, 6)
    );
    println!(
        "  onset (singular limit pi_s pi_v = pi_l / 3): pi_s = {}  pi_v = {}  pi_l = {:.6e}  margin {}",
        sci_or_none(cf.onset.pi_s),
        sci_or_none(cf.onset.pi_v),
        cf.onset.pi_l,
        cf.onset.margin.map_or("none".into(), |m| format!("{m:+.4}"))
    );
    println!(
        "  Hopf of the outer-branch equilibria (exact): pi_s pi_v = {}",
        sci_or_none(cf.onset.hopf_gain)
    );
    Ok(())
}
