# Running the scene once per point of the parameter space, and exporting runs to VTK.
import functools


@functools.lru_cache(maxsize=None)
def _sizes(scene, overrides):
    # Memoised: snakemake asks for each resource of each job separately.
    return studylib.estimate_run_sizes(scene, overrides)


def _case(wildcards):
    return CASES[RUN_INFO[wildcards.run]["case"]]


def _run_overrides(wildcards):
    return tuple(studylib.run_overrides(_case(wildcards), RUN_INFO[wildcards.run]["params"]))


def _simulate_resources(wildcards, threads, attempt):
    sizes = _sizes(_case(wildcards)["scene"], _run_overrides(wildcards))
    return studylib.resources_from_sizes(sizes, threads, attempt)


rule simulate:
    """One OTM run; the CLI writes the result atomically, and a failure leaves no file."""
    input:
        # Each case's own scene: editing it reruns that case's runs only.
        scene=lambda wildcards: _case(wildcards)["scene"],
    output:
        f"{OUT}/runs/{{run}}/result.nc",
    params:
        # The run's overrides are params, so changing a value (or `set`) reruns the run.
        sets=lambda wildcards: studylib.cli_set_args(_case(wildcards), RUN_INFO[wildcards.run]["params"]),
    threads: STUDY["threads"]
    resources:
        mem_mb=lambda wildcards, threads, attempt: _simulate_resources(wildcards, threads, attempt)["mem_mb"],
        runtime=lambda wildcards, threads, attempt: _simulate_resources(wildcards, threads, attempt)["runtime"],
    log:
        f"{OUT}/logs/simulate/{{run}}.log",
    benchmark:
        f"{OUT}/benchmarks/simulate/{{run}}.tsv"
    shell:
        "otmfrac run {input.scene:q} {params.sets} -o {output:q} --threads {threads} > {log:q} 2>&1"
        " || {{ rc=$?; rm -f {output:q}; exit $rc; }}"


rule export_vtk:
    """ParaView files (.vtu per snapshot, .pvd index) of one run."""
    input:
        f"{OUT}/runs/{{run}}/result.nc",
    output:
        directory(f"{OUT}/vtk/{{run}}"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    log:
        f"{OUT}/logs/export_vtk/{{run}}.log",
    benchmark:
        f"{OUT}/benchmarks/export_vtk/{{run}}.tsv"
    shell:
        "otmfrac export-vtk {input:q} {output:q} > {log:q} 2>&1 || {{ rc=$?; rm -rf {output:q}; exit $rc; }}"
