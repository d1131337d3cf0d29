# A pod to copy checkpoints into the victims volume (the nudge image has no
# shell, and `kubectl cp` needs `tar` in the pod). Any image with tar that
# the nodes have will do: load it like nudge's (README), or let the node
# pull it. Not in kustomization.yaml: applied and deleted by hand.
#   kubectl apply -f deploy/k8s/setup/victims-loader.yaml
#   kubectl -n nudge wait --for=condition=Ready pod/nudge-victims-loader
#   kubectl -n nudge cp CHECKPOINT.safetensors nudge-victims-loader:/victims/NAME.safetensors
#   kubectl -n nudge delete pod nudge-victims-loader
apiVersion: v1
kind: Pod
metadata:
  name: nudge-victims-loader
  namespace: nudge
  labels:
    app.kubernetes.io/name: nudge-victims-loader
    app.kubernetes.io/part-of: nudge
spec:
  restartPolicy: Never
  securityContext:
    runAsNonRoot: true
    runAsUser: 65532
    runAsGroup: 65532
    fsGroup: 65532
    seccompProfile:
      type: RuntimeDefault
  # On the learner's node when it runs (the claim is ReadWriteOnce).
  affinity:
    podAffinity:
      preferredDuringSchedulingIgnoredDuringExecution:
        - weight: 100
          podAffinityTerm:
            labelSelector:
              matchLabels:
                app.kubernetes.io/name: nudge-learner
            topologyKey: kubernetes.io/hostname
  containers:
    - name: loader
      image: busybox:1.36
      imagePullPolicy: IfNotPresent
      command: ["sleep", "3600"]
      securityContext:
        allowPrivilegeEscalation: false
        readOnlyRootFilesystem: true
        capabilities:
          drop: ["ALL"]
      volumeMounts:
        - name: victims
          mountPath: /victims
  volumes:
    - name: victims
      persistentVolumeClaim:
        claimName: nudge-victims
