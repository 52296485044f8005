# Running the scene once per point of the parameter space, and exporting runs to VTK.
import functools


@functools.lru_cache(maxsize=None)
def _sizes(overrides):
    # Memoised: snakemake asks for each resource of each job separately.
    return studylib.estimate_run_sizes(SCENE, overrides)


def _run_overrides(wildcards):
    return tuple(studylib.run_overrides(STUDY, PARAMS.instance(wildcards)))


def _simulate_resources(wildcards, threads, attempt):
    return studylib.resources_from_sizes(_sizes(_run_overrides(wildcards)), threads, attempt)


rule simulate:
    """One OTM run; the CLI writes the result atomically, and a failure leaves no file."""
    input:
        scene=SCENE,
    output:
        f"{OUT}/runs/{RUN}/result.nc",
    params:
        # The run's overrides are params, so changing a value (or `set`) reruns the run.
        sets=lambda wildcards: studylib.cli_set_args(STUDY, PARAMS.instance(wildcards)),
    threads: STUDY["threads"]
    resources:
        mem_mb=lambda wildcards, threads, attempt: _simulate_resources(wildcards, threads, attempt)["mem_mb"],
        runtime=lambda wildcards, threads, attempt: _simulate_resources(wildcards, threads, attempt)["runtime"],
    log:
        f"{OUT}/logs/simulate/{RUN}.log",
    benchmark:
        f"{OUT}/benchmarks/simulate/{RUN}.tsv"
    shell:
        "otmfrac run {input.scene:q} {params.sets} -o {output:q} --threads {threads} > {log:q} 2>&1"
        " || {{ rc=$?; rm -f {output:q}; exit $rc; }}"


rule export_vtk:
    """ParaView files (.vtu per snapshot, .pvd index) of one run."""
    input:
        f"{OUT}/runs/{RUN}/result.nc",
    output:
        directory(f"{OUT}/vtk/{RUN}"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    log:
        f"{OUT}/logs/export_vtk/{RUN}.log",
    benchmark:
        f"{OUT}/benchmarks/export_vtk/{RUN}.tsv"
    shell:
        "otmfrac export-vtk {input:q} {output:q} > {log:q} 2>&1 || {{ rc=$?; rm -rf {output:q}; exit $rc; }}"
