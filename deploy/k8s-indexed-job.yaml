# Render an animation as a Kubernetes Indexed Job: pod k renders block k of
# `completions` contiguous blocks of frames (`--shard auto` reads
# JOB_COMPLETION_INDEX; --shards must equal `completions`). Every pod
# mounts one ReadWriteMany volume holding the scene, the shared node cache
# and the frames. The union of the pods' frames is, byte for byte, what
# one `avis render` of the whole sequence writes.
#
#   kubectl apply -f deploy/k8s-indexed-job.yaml
#
# The image needs the avis binary on PATH (`cargo install --path cli --locked`)
# and the scene's assets under /work/scene.
apiVersion: batch/v1
kind: Job
metadata:
  name: avis-render
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: avis
          image: avis:latest
          command: ["avis", "render", "/work/scene/fox_walk.toml", "--shard", "auto", "--shards", "8", "--cache", "/work/cache", "-o", "/work/frames/fox_walk.exr"]
          resources:
            requests: { cpu: "8", memory: 8Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: avis-work }
